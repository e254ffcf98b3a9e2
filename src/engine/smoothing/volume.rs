//! Volume preservation: curvature flows shrink closed surfaces (a sphere of radius r loses
//! `dr/dt = -2 / r`), so after every step each closed component is scaled about its volume
//! centroid back to its initial enclosed volume (Desbrun et al. 1999, section 4.4).
//!
//! A component is closed when every one of its vertices is an interior manifold vertex. Its
//! signed enclosed volume is `sum_f x0 . (x1 x x2) / 6` over its faces (positive for outward
//! winding); open or non-manifold components enclose no volume and are left as they are.

use rayon::prelude::*;

use crate::engine::mesh::{Topology, TriMesh, VertexKind};
use crate::engine::vector::{add, axpy, cross, dot, scale, sub};

/// Per-component volume bookkeeping for one topology.
#[derive(Debug, Clone)]
pub struct VolumeKeeper {
    /// Component of each vertex (`u32::MAX` for isolated vertices).
    component_of: Vec<u32>,
    /// Initial signed volume per component; `None` where the component is not closed.
    initial: Vec<Option<f64>>,
}

/// Enclosed volume and first moment of one component.
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    volume: f64,
    /// `sum volume_tet * centroid_tet` (the centroid is `sum moment / volume`).
    moment: [f64; 3],
}

impl VolumeKeeper {
    pub fn new(mesh: &TriMesh, topology: &Topology) -> Self {
        let n = mesh.vertex_count();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn find(parent: &mut [u32], mut v: u32) -> u32 {
            while parent[v as usize] != v {
                parent[v as usize] = parent[parent[v as usize] as usize];
                v = parent[v as usize];
            }
            v
        }
        for f in mesh.faces() {
            let root = find(&mut parent, f[0]);
            for &v in &f[1..] {
                let r = find(&mut parent, v);
                parent[r as usize] = root;
            }
        }
        let mut label_of_root = vec![u32::MAX; n];
        let mut component_of = vec![u32::MAX; n];
        let mut closed = Vec::new();
        for (v, &kind) in topology.vertex_kinds().iter().enumerate() {
            if kind == VertexKind::Isolated {
                continue;
            }
            let root = find(&mut parent, v as u32) as usize;
            if label_of_root[root] == u32::MAX {
                label_of_root[root] = closed.len() as u32;
                closed.push(true);
            }
            let c = label_of_root[root];
            component_of[v] = c;
            closed[c as usize] &= kind == VertexKind::Interior;
        }
        let mut keeper = Self {
            component_of,
            initial: vec![None; closed.len()],
        };
        let moments = keeper.moments(mesh.positions(), mesh.faces());
        keeper.initial = closed
            .iter()
            .zip(&moments)
            .map(|(&closed, m)| (closed && m.volume != 0.0).then_some(m.volume))
            .collect();
        keeper
    }

    /// Number of closed components whose volume is kept.
    pub fn closed_components(&self) -> usize {
        self.initial.iter().flatten().count()
    }

    /// Sum of the closed components' initial volumes.
    pub fn initial_total(&self) -> f64 {
        self.initial.iter().flatten().sum()
    }

    /// Sum of the closed components' current volumes.
    pub fn total(&self, positions: &[[f64; 3]], faces: &[[u32; 3]]) -> f64 {
        self.moments(positions, faces)
            .iter()
            .zip(&self.initial)
            .filter(|(_, initial)| initial.is_some())
            .map(|(m, _)| m.volume)
            .sum()
    }

    fn moments(&self, positions: &[[f64; 3]], faces: &[[u32; 3]]) -> Vec<Moments> {
        let mut out = vec![Moments::default(); self.initial.len()];
        for f in faces {
            let [a, b, c] = f.map(|v| &positions[v as usize]);
            let volume = dot(a, &cross(b, c)) / 6.0;
            let m = &mut out[self.component_of[f[0] as usize] as usize];
            m.volume += volume;
            // The tetrahedron (0, a, b, c) has its centroid at (a + b + c) / 4.
            let centroid = scale(&add(&add(a, b), c), 0.25);
            axpy(&mut m.moment, volume, &centroid);
        }
        out
    }

    /// Scales each closed component of `positions` about its volume centroid so that it
    /// encloses its initial volume again. A component whose volume changed sign (turned inside
    /// out) or vanished is left alone.
    pub fn restore(&self, positions: &mut [[f64; 3]], faces: &[[u32; 3]]) {
        let moments = self.moments(positions, faces);
        let transforms: Vec<Option<([f64; 3], f64)>> = moments
            .iter()
            .zip(&self.initial)
            .map(|(m, initial)| {
                let initial = (*initial)?;
                let ratio = initial / m.volume;
                (ratio.is_finite() && ratio > 0.0)
                    .then(|| (scale(&m.moment, 1.0 / m.volume), ratio.cbrt()))
            })
            .collect();
        positions
            .par_iter_mut()
            .zip(&self.component_of)
            .for_each(|(x, &c)| {
                if let Some(Some((center, s))) = transforms.get(c as usize) {
                    *x = add(center, &scale(&sub(x, center), *s));
                }
            });
    }
}
