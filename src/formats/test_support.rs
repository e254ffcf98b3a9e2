//! Shared pieces of the readers' tests.

use crate::engine::shapes::SplitMix64;

/// Applies one to four random edits to `bytes` (a byte from `alphabet`, a random byte, a
/// truncation or a deletion), for the "mutated bytes never panic" tests of every reader.
pub(crate) fn mutate(bytes: &mut Vec<u8>, rng: &mut SplitMix64, alphabet: &[u8]) {
    for _ in 0..1 + rng.below(4) {
        if bytes.is_empty() {
            return;
        }
        let at = rng.below(bytes.len() as u64) as usize;
        match rng.below(4) {
            0 => bytes[at] = alphabet[rng.below(alphabet.len() as u64) as usize],
            1 => bytes[at] = rng.next_u64() as u8,
            2 => bytes.truncate(at),
            _ => {
                bytes.remove(at);
            }
        }
    }
}

/// A binary STL of `facets` facets after an 80-byte header starting with `header`.
pub(crate) fn binary_stl(header: &[u8], facets: u32) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out[..header.len()].copy_from_slice(header);
    out.extend_from_slice(&facets.to_le_bytes());
    for f in 0..facets {
        for k in 0..12u32 {
            out.extend_from_slice(&((f + k % 3) as f32).to_le_bytes());
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}
