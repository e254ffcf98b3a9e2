//! The false-colour plot: per-vertex attributes ([`VertexAttribute`]) and the `COLOR_0` of a
//! scalar ([`ColorBy`]): a [`Colormap`] interpolated in sRGB and converted to linear RGB, over
//! the given range or a robust default ([`plot_range`]: the 2nd to 98th percentile of the
//! defined values, symmetric about 0 for a signed quantity); undefined vertices grey.

mod tables;

use rayon::prelude::*;

use crate::engine::CurvatureAnalysis;
use crate::engine::options::named_options;
use crate::formats::quantities::{Quantity, Value as QuantityValue};
pub(crate) use tables::{CIVIDIS, COOL_WARM, VIRIDIS};

/// The colour maps of a plot (`?colormap=`, `--colormap`). Default: by the quantity shown
/// ([`Colormap::for_quantity`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Colormap {
    /// matplotlib's viridis: sequential, dark blue to yellow, perceptually uniform (the
    /// type's `Default`, as for an unsigned quantity).
    #[default]
    Viridis,
    /// cividis: sequential, dark blue to yellow, readable with colour-vision deficiencies.
    Cividis,
    /// Moreland's cool to warm: diverging, blue through light grey (the middle) to red.
    CoolWarm,
    /// MeshLab's quality ramp: red, yellow, green, cyan, blue in four equal steps (so the
    /// lowest values are red, as in MeshLab's "Colorize by vertex quality").
    Rainbow,
}

named_options!(Colormap {
    Viridis => "viridis",
    Cividis => "cividis",
    CoolWarm => "cool_warm",
    Rainbow => "rainbow",
});

/// MeshLab's (vcglib's `Color4::SetColorRamp`) five sRGB stops, evenly spaced.
const RAINBOW_STOPS: [[f32; 3]; 5] = [
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 1.0],
    [0.0, 0.0, 1.0],
];

/// `stops` (evenly spaced from 0 to 1) at `t` in [0, 1], interpolated linearly.
fn interpolate(stops: &[[f32; 3]], t: f64) -> [f32; 3] {
    let x = t * (stops.len() - 1) as f64;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = (x - i as f64) as f32;
    let (a, b) = (stops[i], stops[i + 1]);
    [0, 1, 2].map(|k| a[k] + f * (b[k] - a[k]))
}

impl Colormap {
    /// The default map of a quantity: [`Colormap::CoolWarm`] (diverging, 0 in the light middle)
    /// for a signed one, [`Colormap::Viridis`] (sequential) otherwise.
    pub fn for_quantity(q: Quantity) -> Self {
        if q.signed() {
            Colormap::CoolWarm
        } else {
            Colormap::Viridis
        }
    }

    /// The map at `t` in [0, 1] (clamped; NaN gives the middle), **sRGB**-encoded, as a 2D
    /// plot or an sRGB vertex-colour format (PLY, OBJ extensions) would use it.
    pub fn srgb(self, t: f64) -> [f32; 3] {
        let t = if t.is_nan() { 0.5 } else { t.clamp(0.0, 1.0) };
        match self {
            Colormap::Viridis => interpolate(&VIRIDIS, t),
            Colormap::Cividis => interpolate(&CIVIDIS, t),
            Colormap::CoolWarm => interpolate(&COOL_WARM, t),
            Colormap::Rainbow => interpolate(&RAINBOW_STOPS, t),
        }
    }

    /// The map at `t` in [0, 1] (clamped; NaN gives the middle) in **linear** RGB, as glTF's
    /// `COLOR_0` requires: [`Colormap::srgb`] converted with the sRGB transfer function.
    pub fn linear(self, t: f64) -> [f32; 3] {
        self.srgb(t).map(srgb_to_linear)
    }
}

/// One per-vertex output array.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexAttribute {
    /// The glTF attribute semantic, e.g. `"_MEAN_CURVATURE"` (an `_` is prepended if missing).
    pub name: String,
    /// 1 (SCALAR) or 3 (VEC3).
    pub components: usize,
    /// `components` values per vertex, in the vertex order of the mesh written (for
    /// [`augment_gltf`](crate::formats::gltf::augment_gltf), the [`GltfMesh`](crate::formats::gltf::GltfMesh)'s concatenated
    /// order). NaN and infinities mean undefined.
    pub values: Vec<f32>,
}

impl VertexAttribute {
    /// Panics unless the attribute has 1 or 3 components and `components` values for each of
    /// `vertex_count` vertices (a caller bug); `whose` starts the message (`attribute _K`,
    /// `attribute _K of mesh 2`).
    pub(crate) fn assert_fits(&self, vertex_count: usize, whose: &str) {
        assert!(
            self.components == 1 || self.components == 3,
            "{whose}: components must be 1 or 3"
        );
        assert_eq!(
            self.values.len(),
            vertex_count * self.components,
            "{whose}: {} values for {vertex_count} vertices",
            self.values.len()
        );
    }
}

/// The per-vertex scalar the false-colour `COLOR_0` shows.
#[derive(Debug, Clone, PartialEq)]
pub struct ColorBy {
    /// One per vertex; NaN (or infinite) means undefined (grey).
    pub values: Vec<f64>,
    /// The values mapped to the two ends of the colormap; `None`: the 2nd and 98th percentile
    /// of the defined values. A range with a non-finite end counts as `None`.
    pub range: Option<(f64, f64)>,
}

/// sRGB 50 % grey in linear RGB: the colour of undefined vertices.
pub(crate) const UNDEFINED_GREY: [f32; 3] = [0.214_041_14; 3];

/// Converts one sRGB-encoded channel to linear.
#[inline]
pub(crate) fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Viridis in sRGB: [`Colormap::srgb`] of [`Colormap::Viridis`].
pub fn colormap_viridis_srgb(t: f64) -> [f32; 3] {
    Colormap::Viridis.srgb(t)
}

/// Viridis in linear RGB: [`Colormap::linear`] of [`Colormap::Viridis`].
pub fn colormap_viridis(t: f64) -> [f32; 3] {
    Colormap::Viridis.linear(t)
}

/// The `p`-quantile (0..=1) of `v` (non-empty, finite), interpolated linearly between order
/// statistics as numpy's default does; reorders `v`.
pub(crate) fn quantile(v: &mut [f64], p: f64) -> f64 {
    let pos = p * (v.len() - 1) as f64;
    let k = pos.floor() as usize;
    let frac = pos - k as f64;
    let (_, &mut a, rest) = v.select_nth_unstable_by(k, f64::total_cmp);
    if frac > 0.0 && !rest.is_empty() {
        let b = rest.iter().copied().fold(f64::INFINITY, f64::min);
        a + frac * (b - a)
    } else {
        a
    }
}

/// The 2nd and 98th percentile of the finite values, or `None` if there are none: the range
/// [`vertex_colors`] takes when a [`ColorBy`] has none.
pub fn color_range(values: &[f64]) -> Option<(f64, f64)> {
    plot_range(values.iter().copied(), false)
}

/// The default range of a plot: the 2nd and 98th percentile of the defined (finite) values,
/// so that a few extreme vertices (common at creases and boundaries) do not wash out the rest;
/// for a `signed` quantity made symmetric about 0, `(-m, m)` with `m` the larger magnitude of
/// the two, so that 0 sits in the middle of a diverging map. `None` without defined values;
/// all-equal values give equal ends (every vertex the middle colour).
pub fn plot_range(values: impl IntoIterator<Item = f64>, signed: bool) -> Option<(f64, f64)> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let lo = quantile(&mut v, 0.02);
    let hi = quantile(&mut v, 0.98);
    if signed {
        let m = lo.abs().max(hi.abs());
        Some((-m, m))
    } else {
        Some((lo, hi))
    }
}

/// The range [`vertex_colors`] uses for `color`: its own if both ends are finite, else
/// [`color_range`].
pub fn effective_color_range(color: &ColorBy) -> Option<(f64, f64)> {
    color
        .range
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .or_else(|| color_range(&color.values))
}

/// Linear RGBA per vertex: `colormap` over [`effective_color_range`] (its first colour at the
/// range's first end: a reversed range reverses the map), grey where undefined.
pub fn vertex_colors(color: &ColorBy, colormap: Colormap) -> Vec<[f32; 4]> {
    let range = effective_color_range(color);
    color
        .values
        .par_iter()
        .with_min_len(4096)
        .map(|&v| {
            let [r, g, b] = match range {
                Some((lo, hi)) if v.is_finite() => {
                    colormap.linear(if hi == lo { 0.5 } else { (v - lo) / (hi - lo) })
                }
                _ => UNDEFINED_GREY,
            };
            [r, g, b, 1.0]
        })
        .collect()
}

/// `q` in input vertex order as a glTF attribute named `_` + the upper-cased wire name
/// (`_MEAN_CURVATURE`); `None` for `vertex_status` (a name, not a number). `vertex_flags` is
/// written as float (exact: the flags fit in 16 bits).
pub fn quantity_attribute(analysis: &CurvatureAnalysis, q: Quantity) -> Option<VertexAttribute> {
    if q == Quantity::VertexStatus {
        return None;
    }
    let n = analysis.input_vertex_count();
    let components = q.components();
    let mut values = Vec::with_capacity(n * components);
    for v in 0..n {
        match q.value(analysis, analysis.welded_vertex(v)) {
            QuantityValue::Scalar(x) => values.push(x as f32),
            QuantityValue::Vector(x) => values.extend(x.map(|c| c as f32)),
            QuantityValue::Bits(b) => values.push(b as f32),
            QuantityValue::Name(_) => return None,
        }
    }
    Some(VertexAttribute {
        name: format!("_{}", q.name().to_ascii_uppercase()),
        components,
        values,
    })
}

/// A scalar quantity in input vertex order as a [`ColorBy`]; `None` for vector quantities and
/// `vertex_status`.
pub fn quantity_color(
    analysis: &CurvatureAnalysis,
    q: Quantity,
    range: Option<(f64, f64)>,
) -> Option<ColorBy> {
    let n = analysis.input_vertex_count();
    let mut values = Vec::with_capacity(n);
    for v in 0..n {
        match q.value(analysis, analysis.welded_vertex(v)) {
            QuantityValue::Scalar(x) => values.push(x),
            QuantityValue::Bits(b) => values.push(b as f64),
            _ => return None,
        }
    }
    Some(ColorBy { values, range })
}

#[cfg(test)]
mod tests;
