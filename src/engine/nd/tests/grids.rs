//! Grids to complexes: counts, orientation, conformity, values and errors.

use super::{dot3, random_values, sub3};
use crate::engine::nd::operator::fill_stiffness;
use crate::engine::nd::*;
use crate::engine::operators::ring::RingParams;
use crate::engine::shapes::SplitMix64;
use crate::engine::vector::cross;

#[test]
fn grids_are_conforming_oriented_complexes() {
    let (d, h, w) = (3, 4, 5);
    let values: Vec<f64> = (0..d * h * w * 2)
        .map(|i| (i as f64 * 0.37).sin())
        .collect();
    let volume = VolumeComplex::volume(&values, [d, h, w], 2, &GridParams::default()).unwrap();
    let c = volume.complex();
    assert_eq!(
        (c.dimension(), c.vertex_count(), c.cell_count()),
        (5, 60, 6 * 2 * 3 * 4)
    );
    assert_eq!(c.point(1 + 5 + 20)[..3], [1.0, 1.0, 1.0]);
    for cell in c.cells() {
        let p = cell.map(|v| {
            let q = c.point(v as usize);
            [q[0], q[1], q[2]]
        });
        let det = dot3(
            &sub3(&p[1], &p[0]),
            &cross(&sub3(&p[2], &p[0]), &sub3(&p[3], &p[0])),
        );
        assert!(
            (det - 1.0).abs() < 1e-15,
            "every Kuhn tetrahedron has volume 1/6"
        );
    }
    let topology = c.topology();
    assert_eq!(topology.counts.non_manifold_vertices, 0);
    assert_eq!(
        topology.counts.boundary_faces,
        4 * (h - 1) * (w - 1) + 4 * (d - 1) * (w - 1) + 4 * (d - 1) * (h - 1)
    );
    assert_eq!(topology.counts.boundary_vertices, 60 - 6);
    let round_trip = volume.values();
    assert!(
        round_trip
            .iter()
            .zip(&values)
            .all(|(a, b)| (a - b).abs() <= 1e-15)
    );
    // beta maps the range to DEFAULT_RANGE_SPACINGS spacings.
    let range = values.iter().cloned().fold(f64::MIN, f64::max)
        - values.iter().cloned().fold(f64::MAX, f64::min);
    assert!((volume.beta() * range - grid::DEFAULT_RANGE_SPACINGS).abs() < 1e-12);

    let image = ImageComplex::image(
        &values[..h * w],
        [h, w],
        1,
        &GridParams {
            spacing: 0.5,
            value_scale: ValueScale::Fixed(2.0),
        },
    )
    .unwrap();
    let c = image.complex();
    assert_eq!((c.dimension(), c.cell_count()), (3, 2 * 3 * 4));
    assert_eq!(c.point(w + 2), &[1.0, 0.5, 2.0 * values[w + 2]]);
    for cell in c.cells() {
        let p = cell.map(|v| c.point(v as usize).to_vec());
        let det =
            (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]);
        assert!(det > 0.0, "counter-clockwise in (x, y)");
    }
    let topology = c.topology();
    assert!(topology.counts().is_oriented_manifold() && topology.counts().boundary_loops == 1);
    // On a flat image the stiffness is the 5-point stencil.
    let flat = ImageComplex::image(&vec![0.0; h * w], [h, w], 1, &GridParams::default()).unwrap();
    let (l, _) = stiffness_and_masses(
        flat.complex(),
        &flat.complex().topology(),
        &RingParams::default(),
    );
    let centre = w + 1;
    assert_eq!(
        (
            l.get(centre, centre),
            l.get(centre, centre + 1),
            l.get(centre, centre + w + 1)
        ),
        (4.0, -1.0, 0.0)
    );
}

#[test]
fn grid_errors_name_the_culprit() {
    let p = GridParams::default();
    assert!(matches!(
        ImageComplex::image(&[0.0; 5], [2, 3], 1, &p),
        Err(ComplexError::GridShape {
            expected: 6,
            values: 5,
            ..
        })
    ));
    assert!(matches!(
        ImageComplex::image(&[0.0; 3], [1, 3], 1, &p),
        Err(ComplexError::GridTooSmall { axis: 0, size: 1 })
    ));
    let mut v = vec![0.0; 12];
    v[7] = f64::NAN;
    assert!(matches!(
        ImageComplex::image(&v, [2, 3], 2, &p),
        Err(ComplexError::NonFiniteValue { index: 7, .. })
    ));
    let bad = GridParams { spacing: 0.0, ..p };
    assert!(matches!(
        ImageComplex::image(&[0.0; 4], [2, 2], 1, &bad),
        Err(ComplexError::Parameter(_))
    ));
    let constant = ImageComplex::image(&[3.0; 4], [2, 2], 1, &p).unwrap();
    assert_eq!(constant.beta(), 1.0);
}

/// `L` and `M` assembled cell by cell through `layered` equal the per-vertex assembly through
/// `by_vertex`: entries within 1e-14 of the row's magnitude, masses within 1e-14, `L = L^T` bit
/// for bit; with and without a random conductance.
fn assert_layered_assembly_matches<const K: usize, T: VertexAdjacency>(
    complex: &Complex<K>,
    layered: &T,
    by_vertex: &T,
    rng: &mut SplitMix64,
    label: &str,
) where
    Complex<K>: Simplicial<K>,
{
    assert!(layered.cell_layers().is_some(), "{label}");
    assert!(by_vertex.cell_layers().is_none(), "{label}");
    let count = complex.vertex_count();
    let conductance: Vec<f64> = (0..complex.cells().len()).map(|_| rng.unit()).collect();
    for weights in [None, Some(&conductance[..])] {
        let assemble = |topology: &T| {
            let mut l = stiffness_pattern(topology);
            let mut masses = vec![f64::NAN; count];
            l.values.fill(f64::NAN);
            let params = RingParams::default();
            fill_stiffness(&mut l, &mut masses, complex, topology, &params, weights);
            (l, masses)
        };
        let (a, masses_a) = assemble(layered);
        let (b, masses_b) = assemble(by_vertex);
        assert_eq!(a.row_offsets, b.row_offsets);
        assert_eq!(a.columns, b.columns);
        for r in 0..a.dimension() {
            let (cols, va) = a.row(r);
            let (_, vb) = b.row(r);
            let magnitude: f64 = vb.iter().map(|v| v.abs()).sum();
            for ((&c, &x), &y) in cols.iter().zip(va).zip(vb) {
                assert!(
                    (x - y).abs() <= 1e-14 * magnitude,
                    "{label} ({r}, {c}): {x} vs {y}"
                );
                assert_eq!(x.to_bits(), a.get(c as usize, r).to_bits(), "symmetry");
            }
            assert!((masses_a[r] - masses_b[r]).abs() <= 1e-14 * masses_b[r].abs());
        }
    }
}

#[test]
fn layered_assembly_equals_the_per_vertex_one() {
    let mut rng = SplitMix64::new(77);
    for (shape, channels) in [
        ([4, 5, 6], 1),
        ([3, 2, 7], 2),
        ([2, 2, 2], 1),
        ([6, 3, 3], 3),
    ] {
        let values = random_values(shape.iter().product::<usize>() * channels, &mut rng);
        let grid = VolumeComplex::volume(&values, shape, channels, &GridParams::default()).unwrap();
        let (complex, layered) = (grid.complex(), grid.topology());
        let label = format!("volume {shape:?}");
        assert_layered_assembly_matches(complex, &layered, &complex.topology(), &mut rng, &label);
    }
    for (shape, channels) in [([5, 7], 1), ([2, 2], 3), ([9, 2], 3), ([3, 11], 2)] {
        let values = random_values(shape.iter().product::<usize>() * channels, &mut rng);
        let grid = ImageComplex::image(&values, shape, channels, &GridParams::default()).unwrap();
        let (complex, layered) = (grid.complex(), grid.topology());
        let label = format!("image {shape:?}");
        assert_layered_assembly_matches(complex, &layered, &complex.topology(), &mut rng, &label);
    }
}
