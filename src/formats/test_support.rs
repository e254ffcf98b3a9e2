//! Shared pieces of the readers' tests.

use std::fmt::Debug;

use crate::engine::shapes::SplitMix64;
use crate::formats::{Location, ReadError, ReadErrorKind, ReadLimits, ReadMesh};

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

/// Reads 2000 mutated copies of `seeds`, taken in turn, for the "mutated bytes never panic"
/// test of every reader: [`mutate`] edits each copy with bytes from `alphabet` and a
/// SplitMix64 seeded with `rng_seed`, then `read` reads it and checks whatever it reads.
pub(crate) fn read_mutations(
    rng_seed: u64,
    seeds: &[Vec<u8>],
    alphabet: &[u8],
    read: impl FnMut(&[u8]),
) {
    read_edited(
        rng_seed,
        seeds,
        |bytes, rng| mutate(bytes, rng, alphabet),
        read,
    );
}

/// [`read_mutations`] with another `edit` than [`mutate`].
pub(crate) fn read_edited(
    rng_seed: u64,
    seeds: &[Vec<u8>],
    mut edit: impl FnMut(&mut Vec<u8>, &mut SplitMix64),
    mut read: impl FnMut(&[u8]),
) {
    let mut rng = SplitMix64::new(rng_seed);
    for round in 0..2000 {
        let mut bytes = seeds[round % seeds.len()].clone();
        edit(&mut bytes, &mut rng);
        read(&bytes);
    }
}

/// Asserts that every triangle of `mesh` names one of its vertices.
pub(crate) fn assert_indices_in_range(mesh: &ReadMesh) {
    let n = mesh.positions.len() as u32;
    assert!(mesh.triangles.iter().flatten().all(|&i| i < n));
}

/// Limits of `max_vertices` and `max_triangles`.
pub(crate) fn read_limits(max_vertices: usize, max_triangles: usize) -> ReadLimits {
    ReadLimits {
        max_vertices,
        max_triangles,
    }
}

/// One limit tightened below an input's exact counts, for [`assert_too_large`].
#[derive(Debug, Clone, Copy)]
pub(crate) enum Cap {
    Vertices(usize),
    Triangles(usize),
}

/// Asserts that `read` (a reader on one input) fails under each case's cap on `exact` with
/// `TooLarge` naming the capped limit, at the case's location.
pub(crate) fn assert_too_large<T: Debug>(
    read: impl Fn(&ReadLimits) -> Result<T, ReadError>,
    exact: ReadLimits,
    cases: &[(Cap, Location)],
) {
    for &(cap, location) in cases {
        let (limits, limit) = match cap {
            Cap::Vertices(n) => (
                ReadLimits {
                    max_vertices: n,
                    ..exact
                },
                n,
            ),
            Cap::Triangles(n) => (
                ReadLimits {
                    max_triangles: n,
                    ..exact
                },
                n,
            ),
        };
        let e = read(&limits).unwrap_err();
        assert_eq!(
            (e.kind, e.location),
            (ReadErrorKind::TooLarge { limit }, Some(location)),
            "{cap:?}"
        );
    }
}
