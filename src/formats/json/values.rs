//! One per-vertex value as JSON: numbers in shortest round-trip form (`ryu`), `null` for
//! anything undefined (JSON has no NaN).

use crate::formats::quantities::Value;

/// Appends `x` as a JSON number, or `null` if it is not finite.
#[inline]
pub fn push_number(out: &mut Vec<u8>, x: f64) {
    if x.is_finite() {
        let mut buffer = ryu::Buffer::new();
        out.extend_from_slice(buffer.format_finite(x).as_bytes());
    } else {
        out.extend_from_slice(b"null");
    }
}

/// Appends one vertex's value: a number, a 3-array, a quoted name or an integer; `null` for
/// anything undefined.
#[inline]
pub fn push_value(out: &mut Vec<u8>, value: Value) {
    match value {
        Value::Scalar(x) => push_number(out, x),
        Value::Vector(v) => {
            if v.iter().all(|c| c.is_finite()) {
                out.push(b'[');
                for (k, c) in v.iter().enumerate() {
                    if k > 0 {
                        out.push(b',');
                    }
                    push_number(out, *c);
                }
                out.push(b']');
            } else {
                out.extend_from_slice(b"null");
            }
        }
        Value::Name(name) => {
            out.push(b'"');
            out.extend_from_slice(name.as_bytes());
            out.push(b'"');
        }
        Value::Bits(bits) => out.extend_from_slice(bits.to_string().as_bytes()),
    }
}
