//! Volume preservation: curvature flows shrink closed surfaces (a sphere of radius r loses
//! `dr/dt = -2 / r`), so after every step each closed component gets its initial enclosed
//! volume back by a uniform offset along its vertex normals: the discrete form of the
//! volume-preserving mean curvature flow `v = -(H - mean H) n` (Huisken 1987), whose
//! correction to the plain flow is one normal speed shared by the whole component.
//!
//! Why not Desbrun et al. (1999, section 4.4)'s rescaling about the volume centroid: a shape
//! that the flow thins unevenly (a torus's tube, a flat box, a needle) is rescaled as a whole,
//! so every step turns the thinning into growth of its other dimensions, and the growth
//! compounds: a 32-vertex torus reached 380 times its size in five default steps, a truck's
//! wheels 10^7 times. The normal offset puts the volume back where the flow took it.
//!
//! A component is closed when its faces form a closed oriented surface (every edge traversed as
//! often in one direction as in the other), which admits pinched vertices and faces glued
//! back to back; its signed enclosed volume is `sum_f (a - r) . ((b - r) x (c - r)) / 6` over
//! its faces (positive for outward winding; `r` one of its vertices, which keeps the sum
//! accurate far from the origin). Open components, and those with an edge used unevenly
//! (more faces one way than the other, or a face wound against its neighbours), enclose no
//! volume and are left as they are.
//!
//! With the offset normals `n_i` fixed, the volume after an offset `delta` is a cubic in
//! `delta` (each face's determinant is trilinear in its corners), so the offset is the root of
//! that cubic nearest 0, by Newton's method. A component that a step has shrunk below
//! [`MIN_VOLUME_RATIO`] of its volume (a step far longer than its own size squared: a small
//! part of a large mesh) is not restored but put back where it was before the step: its normals
//! no longer describe the surface it came from.

use glam::DVec3;
use rayon::prelude::*;

use crate::engine::mesh::{Topology, TriMesh, VertexKind};
use crate::engine::status::VertexStatus;
use crate::engine::vector::{add, cross, dot, normalized, scale, sub};

/// Below this fraction of its initial volume after a step, a closed component is put back to
/// its positions before the step instead of being offset (a linear shrink by half or more in
/// one step).
pub const MIN_VOLUME_RATIO: f64 = 0.5;

/// Per-component volume bookkeeping for one topology.
#[derive(Debug, Clone)]
pub struct VolumeKeeper {
    /// Component of each vertex (`u32::MAX` for isolated vertices).
    component_of: Vec<u32>,
    /// A vertex of each component, the reference point of its volume sums.
    reference: Vec<u32>,
    /// Initial signed volume per component; `None` where the component is not closed.
    initial: Vec<Option<f64>>,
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
        let mut reference = Vec::new();
        // Whether every vertex of the component is an interior vertex with consistently
        // oriented faces (then every edge has one face each way, no further check needed) and
        // whether it has a boundary edge (then it cannot be closed).
        let mut simple = Vec::new();
        let mut open = Vec::new();
        let status = topology.vertex_status();
        for (v, &kind) in topology.vertex_kinds().iter().enumerate() {
            if kind == VertexKind::Isolated {
                continue;
            }
            let root = find(&mut parent, v as u32) as usize;
            if label_of_root[root] == u32::MAX {
                label_of_root[root] = reference.len() as u32;
                reference.push(v as u32);
                simple.push(true);
                open.push(false);
            }
            let c = label_of_root[root] as usize;
            component_of[v] = c as u32;
            simple[c] &= kind == VertexKind::Interior
                && !status[v].contains(VertexStatus::INCONSISTENT_ORIENTATION);
            open[c] |= status[v].contains(VertexStatus::BOUNDARY);
        }
        let balanced = balanced_components(mesh.faces(), &component_of, &simple, &open);
        let closed: Vec<bool> = (0..reference.len())
            .map(|c| simple[c] || (!open[c] && balanced[c]))
            .collect();
        let mut keeper = Self {
            component_of,
            reference,
            initial: vec![None; closed.len()],
        };
        let volumes = keeper.volumes(mesh.positions(), mesh.faces());
        keeper.initial = closed
            .iter()
            .zip(&volumes)
            .map(|(&closed, &v)| (closed && v.is_finite() && v != 0.0).then_some(v))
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
        self.volumes(positions, faces)
            .iter()
            .zip(&self.initial)
            .filter(|(_, initial)| initial.is_some())
            .map(|(v, _)| v)
            .sum()
    }

    /// Signed enclosed volume per component (meaningful for the closed ones).
    fn volumes(&self, positions: &[[f64; 3]], faces: &[[u32; 3]]) -> Vec<f64> {
        let mut out = vec![0.0; self.initial.len()];
        for f in faces {
            let c = self.component_of[f[0] as usize] as usize;
            let r = &positions[self.reference[c] as usize];
            let [a, b, d] = f.map(|v| sub(&positions[v as usize], r));
            out[c] += dot(&a, &cross(&b, &d)) / 6.0;
        }
        out
    }

    /// What [`VolumeKeeper::apply`] would do to `positions` (a step's result): per closed
    /// component, a uniform offset along its area-weighted vertex normals (zero at vertices
    /// marked in `fixed`) that gives it its initial volume back, or, for a component below
    /// [`MIN_VOLUME_RATIO`] of its volume, turned inside out, or whose cubic has no root to
    /// reach, a hold (its positions before the step).
    ///
    /// `speeds` (the anisotropic flow's weights `w_i`) scale each vertex's offset by
    /// `max(w_i, 0)`, so the correction moves the surface where the flow moved it: corners
    /// (`w = 0`) stay, and vertices sharpened by inverse diffusion (`w < 0`) are not pushed.
    pub fn plan(
        &self,
        positions: &[[f64; 3]],
        faces: &[[u32; 3]],
        fixed: &[bool],
        speeds: Option<&[f64]>,
    ) -> VolumePlan {
        let mut normals = offset_normals(positions, faces, fixed);
        if let Some(speeds) = speeds {
            normals
                .par_iter_mut()
                .zip(speeds)
                .for_each(|(n, &w)| *n = scale(n, w.max(0.0)));
        }
        // Per component, the coefficients of 6 V(delta) = c0 + c1 d + c2 d^2 + c3 d^3.
        let mut cubic = vec![[0.0f64; 4]; self.initial.len()];
        for f in faces {
            let c = self.component_of[f[0] as usize] as usize;
            if self.initial[c].is_none() {
                continue;
            }
            let r = &positions[self.reference[c] as usize];
            let [a, b, d] = f.map(|v| sub(&positions[v as usize], r));
            let [na, nb, nd] = f.map(|v| normals[v as usize]);
            let det = |x: &[f64; 3], y: &[f64; 3], z: &[f64; 3]| dot(x, &cross(y, z));
            let k = &mut cubic[c];
            k[0] += det(&a, &b, &d);
            k[1] += det(&na, &b, &d) + det(&a, &nb, &d) + det(&a, &b, &nd);
            k[2] += det(&a, &nb, &nd) + det(&na, &b, &nd) + det(&na, &nb, &d);
            k[3] += det(&na, &nb, &nd);
        }
        let actions: Vec<Action> = cubic
            .iter()
            .zip(&self.initial)
            .map(|(k, initial)| match initial {
                None => Action::Leave,
                Some(v0) => offset_for_volume(k, 6.0 * v0).map_or(Action::Hold, Action::Offset),
            })
            .collect();
        let held = actions.iter().filter(|a| matches!(a, Action::Hold)).count();
        let worst_ratio = cubic
            .iter()
            .zip(&self.initial)
            .zip(&actions)
            .filter(|(_, action)| matches!(action, Action::Hold))
            .map(|((k, v0), _)| v0.map_or(1.0, |v0| k[0] / (6.0 * v0)))
            .fold(1.0f64, f64::min);
        let held_vertices = self
            .component_of
            .iter()
            .filter(|&&c| matches!(actions.get(c as usize), Some(Action::Hold)))
            .count();
        VolumePlan {
            normals,
            actions,
            held,
            held_vertices,
            worst_ratio,
        }
    }

    /// Carries out `plan` on `positions`; `before` holds the positions before the step.
    pub fn apply(&self, plan: &VolumePlan, before: &[[f64; 3]], positions: &mut [[f64; 3]]) {
        positions
            .par_iter_mut()
            .zip(before)
            .zip(&plan.normals)
            .zip(&self.component_of)
            .for_each(|(((x, old), n), &c)| match plan.actions.get(c as usize) {
                Some(Action::Offset(delta)) => *x = add(x, &scale(n, *delta)),
                Some(Action::Hold) => *x = *old,
                _ => {}
            });
    }

    /// [`VolumeKeeper::plan`] and [`VolumeKeeper::apply`]; returns the number of components
    /// held.
    pub fn restore(
        &self,
        before: &[[f64; 3]],
        positions: &mut [[f64; 3]],
        faces: &[[u32; 3]],
        fixed: &[bool],
    ) -> usize {
        let plan = self.plan(positions, faces, fixed, None);
        self.apply(&plan, before, positions);
        plan.held
    }
}

/// What restoring the volumes after one step does, per component.
#[derive(Debug, Clone)]
pub struct VolumePlan {
    normals: Vec<[f64; 3]>,
    actions: Vec<Action>,
    /// Closed components to put back to their positions before the step.
    pub held: usize,
    /// Vertices of those components.
    pub held_vertices: usize,
    /// The smallest fraction of its initial volume a held component has left (1 when none is
    /// held; negative when one turned inside out).
    pub worst_ratio: f64,
}

impl VolumePlan {
    /// Whether `halvings` splits of the step are expected to keep every held component above
    /// [`MIN_VOLUME_RATIO`]: an implicit step of `dt` shrinks a component's linear size by
    /// about `1 / (1 + c dt)`, so `c dt` is read off the ratio reached and divided by
    /// `2^halvings`.
    pub fn split_can_help(&self, halvings: u32) -> bool {
        if !(self.worst_ratio > 0.0) {
            return false;
        }
        let shrink_rate = self.worst_ratio.cbrt().recip() - 1.0;
        let predicted = (1.0 + shrink_rate / f64::from(1u32 << halvings.min(30))).powi(-3);
        predicted >= MIN_VOLUME_RATIO
    }
}

#[derive(Debug, Clone, Copy)]
enum Action {
    /// Not a closed component.
    Leave,
    /// Move every vertex by this multiple of its offset normal.
    Offset(f64),
    /// Put back to the positions before the step.
    Hold,
}

/// The offset `delta` at which the cubic `k` (coefficients of `6 V(delta)`, constant first)
/// reaches `target` (= 6 V0), by Newton's method from 0; `None` when the component has lost
/// more than [`1 - MIN_VOLUME_RATIO`](MIN_VOLUME_RATIO) of its volume or turned inside out,
/// when the volume does not grow along the normals, or when the iteration does not converge.
fn offset_for_volume(k: &[f64; 4], target: f64) -> Option<f64> {
    let value = |d: f64| k[0] + d * (k[1] + d * (k[2] + d * k[3]));
    let slope = |d: f64| k[1] + d * (2.0 * k[2] + d * 3.0 * k[3]);
    let ratio = k[0] / target;
    if !(ratio.is_finite() && ratio >= MIN_VOLUME_RATIO) {
        return None;
    }
    let mut delta = 0.0;
    for _ in 0..60 {
        let s = slope(delta);
        // The volume must grow outwards (shrink inwards) along the path, or the offset is not
        // the one that undoes the flow's shrinking.
        if !(s.is_finite() && s * target.signum() > 0.0) {
            return None;
        }
        let step = (target - value(delta)) / s;
        delta += step;
        if step.abs() <= 1e-15 * delta.abs().max(f64::MIN_POSITIVE)
            || (value(delta) - target).abs() <= 1e-14 * target.abs()
        {
            return delta.is_finite().then_some(delta);
        }
    }
    None
}

/// Unit area-weighted vertex normals (the direction of each vertex's volume gradient), zero at
/// fixed vertices and where the incident faces' area vectors cancel.
fn offset_normals(positions: &[[f64; 3]], faces: &[[u32; 3]], fixed: &[bool]) -> Vec<[f64; 3]> {
    let mut sums = vec![DVec3::ZERO; positions.len()];
    for f in faces {
        let [a, b, c] = f.map(|v| DVec3::from_array(positions[v as usize]));
        let area_vector = (b - a).cross(c - a);
        for &v in f {
            sums[v as usize] += area_vector;
        }
    }
    sums.par_iter()
        .zip(fixed)
        .map(|(s, &fixed)| {
            if fixed {
                [0.0; 3]
            } else {
                normalized(&s.to_array()).unwrap_or([0.0; 3])
            }
        })
        .collect()
}

/// Whether each component's faces form a closed oriented surface: every undirected edge is
/// traversed as often from its lower to its higher vertex as back. Only components that are
/// neither `simple` (already known closed) nor `open` (a boundary edge) are checked.
fn balanced_components(
    faces: &[[u32; 3]],
    component_of: &[u32],
    simple: &[bool],
    open: &[bool],
) -> Vec<bool> {
    let mut balanced = vec![true; simple.len()];
    let mut edges: Vec<(u64, i32)> = faces
        .iter()
        .filter(|f| {
            let c = component_of[f[0] as usize] as usize;
            !simple[c] && !open[c]
        })
        .flat_map(|f| {
            (0..3).map(move |k| {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
                (key, if a < b { 1 } else { -1 })
            })
        })
        .collect();
    edges.par_sort_unstable_by_key(|e| e.0);
    for group in edges.chunk_by(|x, y| x.0 == y.0) {
        if group.iter().map(|e| e.1).sum::<i32>() != 0 {
            let lower = (group[0].0 >> 32) as usize;
            balanced[component_of[lower] as usize] = false;
        }
    }
    balanced
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_offset_reaches_the_target_volume_of_a_cubic() {
        // A unit sphere offset by d encloses v (1 + d)^3 = v (1 + 3d + 3d^2 + d^3); one that
        // has lost half its volume, v (0.5 + 3d + 3d^2 + d^3), needs (1 + d)^3 = 1.5.
        let v = 4.0 / 3.0 * std::f64::consts::PI;
        let k = [6.0 * v * 0.5, 6.0 * v * 3.0, 6.0 * v * 3.0, 6.0 * v];
        let d = offset_for_volume(&k, 6.0 * v).unwrap();
        let reached = k[0] + d * (k[1] + d * (k[2] + d * k[3]));
        assert!((reached / (6.0 * v) - 1.0).abs() < 1e-13, "{reached}");
        assert!((d - (1.5f64.cbrt() - 1.0)).abs() < 1e-14, "{d}");
        // Lost more than 7/8: no offset.
        let collapsed = [6.0 * v * 0.1, k[1], k[2], k[3]];
        assert_eq!(offset_for_volume(&collapsed, 6.0 * v), None);
        // Turned inside out: no offset.
        let inverted = [-6.0 * v * 0.5, k[1], k[2], k[3]];
        assert_eq!(offset_for_volume(&inverted, 6.0 * v), None);
    }
}
