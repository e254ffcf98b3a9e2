//! Writers of engine results in client formats. Everything here reads engine types and writes
//! bytes; the mapping from welded to input vertices happens here, so every array comes out in
//! the client's own vertex order.

pub mod json;
pub mod obj;
pub mod quantities;

pub use quantities::Quantity;
