//! glTF output: the client's own glTF with per-vertex results added ([`augment_gltf`]), or a
//! minimal GLB for meshes that came in another format ([`mesh_to_glb`]).
//!
//! What [`augment_gltf`] writes: a GLB holding the input document unchanged — scenes, nodes,
//! meshes, materials, textures, images, samplers, skins, animations, morph targets, cameras,
//! extensions, extras and `extensionsUsed`/`extensionsRequired` (so a file that required
//! `KHR_mesh_quantization` still does) — with these differences:
//! - every buffer that has data (GLB BIN chunk, `data:` URI, uploaded file) is copied into the
//!   one GLB binary buffer (4-byte aligned, so every accessor keeps its alignment) and every
//!   buffer view is re-pointed (`EXT_meshopt_compression` views too). Buffers without any data
//!   (meshopt fallback buffers without `uri`) are kept as they are, after buffer 0;
//! - images with a `data:` URI or an uploaded `uri` are embedded the same way (`bufferView` +
//!   `mimeType`, taken from the image, else sniffed from the bytes; an image of unknown type
//!   keeps its `uri`). An image whose file was not uploaded becomes a 1 x 1 white PNG (so the
//!   GLB is self-contained and valid, and the colours show unmodulated), its `uri` kept in
//!   the image's `extras` as `beltrami_missing_uri`;
//! - every triangle primitive read by [`read_gltf`](crate::formats::gltf::read_gltf) gets,
//!   per [`VertexAttribute`], a FLOAT SCALAR or VEC3 accessor of that name (an `_` is put in
//!   front of names that lack one: glTF application-specific semantics must start with `_`);
//!   an attribute of the same name already there is replaced. Primitives sharing a POSITION
//!   accessor share these accessors too;
//! - with `color`, every such primitive gets `COLOR_0` (FLOAT VEC4, linear RGB, alpha 1) from
//!   the viridis colormap, replacing any `COLOR_0` it had; triangle primitives without a
//!   material get a plain one (white, non-metallic, double-sided) so that the colours show:
//!   glTF's default material is fully metallic, which renders vertex colours nearly black.
//!   Existing materials are kept, so a coloured or textured material tints the plot;
//! - the JSON is re-serialised: key order and number formatting may differ from the input
//!   (serde_json), values do not (f64 parsing is best-effort: at most one ulp of an f64, far
//!   below the f32 precision glTF uses).
//!
//! Undefined values (NaN or infinite): glTF forbids NaN and infinity in accessors (the Khronos
//! validator reports `ACCESSOR_INVALID_FLOAT` as an error), so they are written as `0.0`, and
//! an attribute that has any undefined vertex in a mesh gets a companion `<NAME>_VALID`
//! accessor on every primitive of that mesh: UNSIGNED_BYTE SCALAR, `1` where all components
//! of the vertex are defined, `0` where not, stored with `byteStride` 4 because vertex
//! attribute elements must be 4-byte aligned. Attributes without undefined vertices get none.
//! Undefined vertices are neutral grey in `COLOR_0`.
//!
//! Colormap: matplotlib's viridis (256 entries, by van der Walt, Smith and Firing, CC0),
//! interpolated linearly in sRGB and converted to linear RGB as glTF requires for `COLOR_0`.
//! The value range is [`ColorBy::range`] when given (a reversed range reverses the map), else
//! the 2nd to 98th percentile of the defined values ([`color_range`]), so that a few extreme
//! vertices (common for curvature at creases and boundaries) do not wash out the rest; values
//! outside the range get the end colours; equal ends give every defined vertex the middle
//! colour.

use rayon::prelude::*;
use serde_json::{Map, Value, json};

use crate::engine::CurvatureAnalysis;
use crate::formats::gltf::GltfMeshes;
use crate::formats::gltf::container::{
    Container, decode_data_uri, load_buffer, lookup_resource, sniff_image_mime_type,
    split_container,
};
use crate::formats::quantities::{Quantity, Value as QuantityValue};
use crate::formats::write::{MeshWriteError, Precision, check_mesh};
use crate::formats::{MeshFormat, ReadError, ReadErrorKind};

/// One per-vertex output array.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexAttribute {
    /// The glTF attribute semantic, e.g. `"_MEAN_CURVATURE"` (an `_` is prepended if missing).
    pub name: String,
    /// 1 (SCALAR) or 3 (VEC3).
    pub components: usize,
    /// `components` values per vertex, in the vertex order of the mesh written (for
    /// [`augment_gltf`], the [`GltfMesh`](crate::formats::gltf::GltfMesh)'s concatenated
    /// order). NaN and infinities mean undefined.
    pub values: Vec<f32>,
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

pub(crate) const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_INT: u32 = 5125;
pub(crate) const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const MESHOPT_EXTENSIONS: [&str; 2] = ["EXT_meshopt_compression", "KHR_meshopt_compression"];

/// A 1 x 1 white PNG, standing in for images that were not uploaded.
const WHITE_PNG: [u8; 69] = [
    0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44, 0x52,
    0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x02, 0x00, 0x00, 0x00, 0x90, 0x77, 0x53,
    0xde, 0x00, 0x00, 0x00, 0x0c, 0x49, 0x44, 0x41, 0x54, 0x78, 0xda, 0x63, 0xf8, 0xff, 0xff, 0x3f,
    0x00, 0x05, 0xfe, 0x02, 0xfe, 0x33, 0x12, 0x95, 0x14, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e,
    0x44, 0xae, 0x42, 0x60, 0x82,
];

/// sRGB 50 % grey in linear RGB: the colour of undefined vertices.
const UNDEFINED_GREY: [f32; 3] = [0.214_041_14; 3];

/// matplotlib's viridis, 256 sRGB entries (CC0; `_viridis_data` in matplotlib `_cm_listed.py`).
#[rustfmt::skip]
const VIRIDIS: [[f32; 3]; 256] = [
    [0.267004, 0.004874, 0.329415],
    [0.268510, 0.009605, 0.335427],
    [0.269944, 0.014625, 0.341379],
    [0.271305, 0.019942, 0.347269],
    [0.272594, 0.025563, 0.353093],
    [0.273809, 0.031497, 0.358853],
    [0.274952, 0.037752, 0.364543],
    [0.276022, 0.044167, 0.370164],
    [0.277018, 0.050344, 0.375715],
    [0.277941, 0.056324, 0.381191],
    [0.278791, 0.062145, 0.386592],
    [0.279566, 0.067836, 0.391917],
    [0.280267, 0.073417, 0.397163],
    [0.280894, 0.078907, 0.402329],
    [0.281446, 0.084320, 0.407414],
    [0.281924, 0.089666, 0.412415],
    [0.282327, 0.094955, 0.417331],
    [0.282656, 0.100196, 0.422160],
    [0.282910, 0.105393, 0.426902],
    [0.283091, 0.110553, 0.431554],
    [0.283197, 0.115680, 0.436115],
    [0.283229, 0.120777, 0.440584],
    [0.283187, 0.125848, 0.444960],
    [0.283072, 0.130895, 0.449241],
    [0.282884, 0.135920, 0.453427],
    [0.282623, 0.140926, 0.457517],
    [0.282290, 0.145912, 0.461510],
    [0.281887, 0.150881, 0.465405],
    [0.281412, 0.155834, 0.469201],
    [0.280868, 0.160771, 0.472899],
    [0.280255, 0.165693, 0.476498],
    [0.279574, 0.170599, 0.479997],
    [0.278826, 0.175490, 0.483397],
    [0.278012, 0.180367, 0.486697],
    [0.277134, 0.185228, 0.489898],
    [0.276194, 0.190074, 0.493001],
    [0.275191, 0.194905, 0.496005],
    [0.274128, 0.199721, 0.498911],
    [0.273006, 0.204520, 0.501721],
    [0.271828, 0.209303, 0.504434],
    [0.270595, 0.214069, 0.507052],
    [0.269308, 0.218818, 0.509577],
    [0.267968, 0.223549, 0.512008],
    [0.266580, 0.228262, 0.514349],
    [0.265145, 0.232956, 0.516599],
    [0.263663, 0.237631, 0.518762],
    [0.262138, 0.242286, 0.520837],
    [0.260571, 0.246922, 0.522828],
    [0.258965, 0.251537, 0.524736],
    [0.257322, 0.256130, 0.526563],
    [0.255645, 0.260703, 0.528312],
    [0.253935, 0.265254, 0.529983],
    [0.252194, 0.269783, 0.531579],
    [0.250425, 0.274290, 0.533103],
    [0.248629, 0.278775, 0.534556],
    [0.246811, 0.283237, 0.535941],
    [0.244972, 0.287675, 0.537260],
    [0.243113, 0.292092, 0.538516],
    [0.241237, 0.296485, 0.539709],
    [0.239346, 0.300855, 0.540844],
    [0.237441, 0.305202, 0.541921],
    [0.235526, 0.309527, 0.542944],
    [0.233603, 0.313828, 0.543914],
    [0.231674, 0.318106, 0.544834],
    [0.229739, 0.322361, 0.545706],
    [0.227802, 0.326594, 0.546532],
    [0.225863, 0.330805, 0.547314],
    [0.223925, 0.334994, 0.548053],
    [0.221989, 0.339161, 0.548752],
    [0.220057, 0.343307, 0.549413],
    [0.218130, 0.347432, 0.550038],
    [0.216210, 0.351535, 0.550627],
    [0.214298, 0.355619, 0.551184],
    [0.212395, 0.359683, 0.551710],
    [0.210503, 0.363727, 0.552206],
    [0.208623, 0.367752, 0.552675],
    [0.206756, 0.371758, 0.553117],
    [0.204903, 0.375746, 0.553533],
    [0.203063, 0.379716, 0.553925],
    [0.201239, 0.383670, 0.554294],
    [0.199430, 0.387607, 0.554642],
    [0.197636, 0.391528, 0.554969],
    [0.195860, 0.395433, 0.555276],
    [0.194100, 0.399323, 0.555565],
    [0.192357, 0.403199, 0.555836],
    [0.190631, 0.407061, 0.556089],
    [0.188923, 0.410910, 0.556326],
    [0.187231, 0.414746, 0.556547],
    [0.185556, 0.418570, 0.556753],
    [0.183898, 0.422383, 0.556944],
    [0.182256, 0.426184, 0.557120],
    [0.180629, 0.429975, 0.557282],
    [0.179019, 0.433756, 0.557430],
    [0.177423, 0.437527, 0.557565],
    [0.175841, 0.441290, 0.557685],
    [0.174274, 0.445044, 0.557792],
    [0.172719, 0.448791, 0.557885],
    [0.171176, 0.452530, 0.557965],
    [0.169646, 0.456262, 0.558030],
    [0.168126, 0.459988, 0.558082],
    [0.166617, 0.463708, 0.558119],
    [0.165117, 0.467423, 0.558141],
    [0.163625, 0.471133, 0.558148],
    [0.162142, 0.474838, 0.558140],
    [0.160665, 0.478540, 0.558115],
    [0.159194, 0.482237, 0.558073],
    [0.157729, 0.485932, 0.558013],
    [0.156270, 0.489624, 0.557936],
    [0.154815, 0.493313, 0.557840],
    [0.153364, 0.497000, 0.557724],
    [0.151918, 0.500685, 0.557587],
    [0.150476, 0.504369, 0.557430],
    [0.149039, 0.508051, 0.557250],
    [0.147607, 0.511733, 0.557049],
    [0.146180, 0.515413, 0.556823],
    [0.144759, 0.519093, 0.556572],
    [0.143343, 0.522773, 0.556295],
    [0.141935, 0.526453, 0.555991],
    [0.140536, 0.530132, 0.555659],
    [0.139147, 0.533812, 0.555298],
    [0.137770, 0.537492, 0.554906],
    [0.136408, 0.541173, 0.554483],
    [0.135066, 0.544853, 0.554029],
    [0.133743, 0.548535, 0.553541],
    [0.132444, 0.552216, 0.553018],
    [0.131172, 0.555899, 0.552459],
    [0.129933, 0.559582, 0.551864],
    [0.128729, 0.563265, 0.551229],
    [0.127568, 0.566949, 0.550556],
    [0.126453, 0.570633, 0.549841],
    [0.125394, 0.574318, 0.549086],
    [0.124395, 0.578002, 0.548287],
    [0.123463, 0.581687, 0.547445],
    [0.122606, 0.585371, 0.546557],
    [0.121831, 0.589055, 0.545623],
    [0.121148, 0.592739, 0.544641],
    [0.120565, 0.596422, 0.543611],
    [0.120092, 0.600104, 0.542530],
    [0.119738, 0.603785, 0.541400],
    [0.119512, 0.607464, 0.540218],
    [0.119423, 0.611141, 0.538982],
    [0.119483, 0.614817, 0.537692],
    [0.119699, 0.618490, 0.536347],
    [0.120081, 0.622161, 0.534946],
    [0.120638, 0.625828, 0.533488],
    [0.121380, 0.629492, 0.531973],
    [0.122312, 0.633153, 0.530398],
    [0.123444, 0.636809, 0.528763],
    [0.124780, 0.640461, 0.527068],
    [0.126326, 0.644107, 0.525311],
    [0.128087, 0.647749, 0.523491],
    [0.130067, 0.651384, 0.521608],
    [0.132268, 0.655014, 0.519661],
    [0.134692, 0.658636, 0.517649],
    [0.137339, 0.662252, 0.515571],
    [0.140210, 0.665859, 0.513427],
    [0.143303, 0.669459, 0.511215],
    [0.146616, 0.673050, 0.508936],
    [0.150148, 0.676631, 0.506589],
    [0.153894, 0.680203, 0.504172],
    [0.157851, 0.683765, 0.501686],
    [0.162016, 0.687316, 0.499129],
    [0.166383, 0.690856, 0.496502],
    [0.170948, 0.694384, 0.493803],
    [0.175707, 0.697900, 0.491033],
    [0.180653, 0.701402, 0.488189],
    [0.185783, 0.704891, 0.485273],
    [0.191090, 0.708366, 0.482284],
    [0.196571, 0.711827, 0.479221],
    [0.202219, 0.715272, 0.476084],
    [0.208030, 0.718701, 0.472873],
    [0.214000, 0.722114, 0.469588],
    [0.220124, 0.725509, 0.466226],
    [0.226397, 0.728888, 0.462789],
    [0.232815, 0.732247, 0.459277],
    [0.239374, 0.735588, 0.455688],
    [0.246070, 0.738910, 0.452024],
    [0.252899, 0.742211, 0.448284],
    [0.259857, 0.745492, 0.444467],
    [0.266941, 0.748751, 0.440573],
    [0.274149, 0.751988, 0.436601],
    [0.281477, 0.755203, 0.432552],
    [0.288921, 0.758394, 0.428426],
    [0.296479, 0.761561, 0.424223],
    [0.304148, 0.764704, 0.419943],
    [0.311925, 0.767822, 0.415586],
    [0.319809, 0.770914, 0.411152],
    [0.327796, 0.773980, 0.406640],
    [0.335885, 0.777018, 0.402049],
    [0.344074, 0.780029, 0.397381],
    [0.352360, 0.783011, 0.392636],
    [0.360741, 0.785964, 0.387814],
    [0.369214, 0.788888, 0.382914],
    [0.377779, 0.791781, 0.377939],
    [0.386433, 0.794644, 0.372886],
    [0.395174, 0.797475, 0.367757],
    [0.404001, 0.800275, 0.362552],
    [0.412913, 0.803041, 0.357269],
    [0.421908, 0.805774, 0.351910],
    [0.430983, 0.808473, 0.346476],
    [0.440137, 0.811138, 0.340967],
    [0.449368, 0.813768, 0.335384],
    [0.458674, 0.816363, 0.329727],
    [0.468053, 0.818921, 0.323998],
    [0.477504, 0.821444, 0.318195],
    [0.487026, 0.823929, 0.312321],
    [0.496615, 0.826376, 0.306377],
    [0.506271, 0.828786, 0.300362],
    [0.515992, 0.831158, 0.294279],
    [0.525776, 0.833491, 0.288127],
    [0.535621, 0.835785, 0.281908],
    [0.545524, 0.838039, 0.275626],
    [0.555484, 0.840254, 0.269281],
    [0.565498, 0.842430, 0.262877],
    [0.575563, 0.844566, 0.256415],
    [0.585678, 0.846661, 0.249897],
    [0.595839, 0.848717, 0.243329],
    [0.606045, 0.850733, 0.236712],
    [0.616293, 0.852709, 0.230052],
    [0.626579, 0.854645, 0.223353],
    [0.636902, 0.856542, 0.216620],
    [0.647257, 0.858400, 0.209861],
    [0.657642, 0.860219, 0.203082],
    [0.668054, 0.861999, 0.196293],
    [0.678489, 0.863742, 0.189503],
    [0.688944, 0.865448, 0.182725],
    [0.699415, 0.867117, 0.175971],
    [0.709898, 0.868751, 0.169257],
    [0.720391, 0.870350, 0.162603],
    [0.730889, 0.871916, 0.156029],
    [0.741388, 0.873449, 0.149561],
    [0.751884, 0.874951, 0.143228],
    [0.762373, 0.876424, 0.137064],
    [0.772852, 0.877868, 0.131109],
    [0.783315, 0.879285, 0.125405],
    [0.793760, 0.880678, 0.120005],
    [0.804182, 0.882046, 0.114965],
    [0.814576, 0.883393, 0.110347],
    [0.824940, 0.884720, 0.106217],
    [0.835270, 0.886029, 0.102646],
    [0.845561, 0.887322, 0.099702],
    [0.855810, 0.888601, 0.097452],
    [0.866013, 0.889868, 0.095953],
    [0.876168, 0.891125, 0.095250],
    [0.886271, 0.892374, 0.095374],
    [0.896320, 0.893616, 0.096335],
    [0.906311, 0.894855, 0.098125],
    [0.916242, 0.896091, 0.100717],
    [0.926106, 0.897330, 0.104071],
    [0.935904, 0.898570, 0.108131],
    [0.945636, 0.899815, 0.112838],
    [0.955300, 0.901065, 0.118128],
    [0.964894, 0.902323, 0.123941],
    [0.974417, 0.903590, 0.130215],
    [0.983868, 0.904867, 0.136897],
    [0.993248, 0.906157, 0.143936],
];

/// Converts one sRGB-encoded channel to linear.
#[inline]
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Viridis at `t` in [0, 1] (clamped; NaN gives the middle), **sRGB**-encoded, as a 2D plot or
/// an sRGB vertex-colour format (PLY, OBJ extensions) would use it.
pub fn colormap_viridis_srgb(t: f64) -> [f32; 3] {
    let t = if t.is_nan() { 0.5 } else { t.clamp(0.0, 1.0) };
    let x = t * 255.0;
    let i = (x.floor() as usize).min(254);
    let f = (x - i as f64) as f32;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    [0, 1, 2].map(|k| a[k] + f * (b[k] - a[k]))
}

/// Viridis at `t` in [0, 1] (clamped; NaN gives the middle) in **linear** RGB, as glTF's
/// `COLOR_0` requires: [`colormap_viridis_srgb`] converted with the sRGB transfer function.
pub fn colormap_viridis(t: f64) -> [f32; 3] {
    colormap_viridis_srgb(t).map(srgb_to_linear)
}

/// The `p`-quantile (0..=1) of `v` (non-empty, finite), interpolated linearly between order
/// statistics as numpy's default does; reorders `v`.
fn quantile(v: &mut [f64], p: f64) -> f64 {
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

/// The default colour range: the 2nd and 98th percentile of the finite values, or `None` if
/// there are none.
pub fn color_range(values: &[f64]) -> Option<(f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let lo = quantile(&mut v, 0.02);
    let hi = quantile(&mut v, 0.98);
    Some((lo, hi))
}

/// The range [`vertex_colors`] uses for `color`: its own if both ends are finite, else
/// [`color_range`].
pub fn effective_color_range(color: &ColorBy) -> Option<(f64, f64)> {
    color
        .range
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .or_else(|| color_range(&color.values))
}

/// Linear RGBA per vertex: viridis over [`effective_color_range`], grey where undefined.
pub fn vertex_colors(color: &ColorBy) -> Vec<[f32; 4]> {
    let range = effective_color_range(color);
    color
        .values
        .par_iter()
        .with_min_len(4096)
        .map(|&v| {
            let [r, g, b] = match range {
                Some((lo, hi)) if v.is_finite() => {
                    colormap_viridis(if hi == lo { 0.5 } else { (v - lo) / (hi - lo) })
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

/// The glTF semantic for an attribute name: `_` prepended when missing.
fn semantic(name: &str) -> String {
    if name.starts_with('_') {
        name.to_string()
    } else {
        format!("_{name}")
    }
}

/// `(attribute semantic, accessor index)` pairs to add to a primitive.
type Semantics = Vec<(String, usize)>;

/// The JSON document and binary buffer being built.
pub(crate) struct Builder {
    pub(crate) doc: Map<String, Value>,
    pub(crate) bin: Vec<u8>,
}

impl Builder {
    pub(crate) fn array(&mut self, key: &str) -> &mut Vec<Value> {
        let entry = self.doc.entry(key).or_insert_with(|| json!([]));
        if !entry.is_array() {
            *entry = json!([]);
        }
        entry.as_array_mut().expect("an array")
    }

    pub(crate) fn push(&mut self, key: &str, value: Value) -> usize {
        let array = self.array(key);
        array.push(value);
        array.len() - 1
    }

    /// Appends `bytes` to the binary buffer at a 4-byte aligned offset; returns the offset.
    pub(crate) fn append(&mut self, bytes: &[u8]) -> usize {
        self.bin.resize(self.bin.len().next_multiple_of(4), 0);
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        offset
    }

    /// A new buffer view of buffer 0 holding `bytes`.
    pub(crate) fn view(
        &mut self,
        bytes: &[u8],
        stride: Option<usize>,
        target: Option<u32>,
    ) -> usize {
        let offset = self.append(bytes);
        let mut view = json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len()});
        if let Some(s) = stride {
            view["byteStride"] = json!(s);
        }
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        self.push("bufferViews", view)
    }

    /// A new accessor over a new view of `bytes`.
    pub(crate) fn accessor(
        &mut self,
        bytes: &[u8],
        stride: Option<usize>,
        target: Option<u32>,
        mut accessor: Value,
    ) -> usize {
        accessor["bufferView"] = json!(self.view(bytes, stride, target));
        self.push("accessors", accessor)
    }

    /// FLOAT VEC3 or SCALAR values with non-finite ones written as 0, and (when `with_valid`)
    /// the `<name>_VALID` companion; returns `(semantic, accessor)` pairs.
    fn attribute(
        &mut self,
        name: &str,
        components: usize,
        values: &[f32],
        with_valid: bool,
    ) -> Semantics {
        let count = values.len() / components;
        let bytes: Vec<u8> = values
            .iter()
            .flat_map(|&x| if x.is_finite() { x } else { 0.0 }.to_le_bytes())
            .collect();
        let type_ = if components == 1 { "SCALAR" } else { "VEC3" };
        let a = self.accessor(
            &bytes,
            None,
            Some(ARRAY_BUFFER),
            json!({"componentType": FLOAT, "count": count, "type": type_}),
        );
        let name = semantic(name);
        let mut out = vec![(name.clone(), a)];
        if with_valid {
            let bytes: Vec<u8> = values
                .chunks_exact(components)
                .flat_map(|v| [v.iter().all(|x| x.is_finite()) as u8, 0, 0, 0])
                .collect();
            let a = self.accessor(
                &bytes,
                Some(4),
                Some(ARRAY_BUFFER),
                json!({"componentType": UNSIGNED_BYTE, "count": count, "type": "SCALAR"}),
            );
            out.push((format!("{name}_VALID"), a));
        }
        out
    }

    /// `COLOR_0` as FLOAT VEC4.
    fn colors(&mut self, colors: &[[f32; 4]]) -> (String, usize) {
        let bytes: Vec<u8> = colors
            .iter()
            .flatten()
            .flat_map(|c| c.to_le_bytes())
            .collect();
        let a = self.accessor(
            &bytes,
            None,
            Some(ARRAY_BUFFER),
            json!({"componentType": FLOAT, "count": colors.len(), "type": "VEC4"}),
        );
        ("COLOR_0".to_string(), a)
    }

    /// A material that shows vertex colours as they are: white, non-metallic, double-sided.
    fn plot_material(&mut self) -> usize {
        self.push(
            "materials",
            json!({
                "name": "beltrami curvature plot",
                "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.8},
                "doubleSided": true,
            }),
        )
    }

    /// The GLB file: JSON chunk (space padded) and BIN chunk (zero padded), or `None` if it
    /// would exceed the 4 GiB a GLB header can describe.
    pub(crate) fn glb(self) -> Option<Vec<u8>> {
        let json = serde_json::to_vec(&Value::Object(self.doc)).expect("JSON values serialise");
        let json_len = json.len().next_multiple_of(4);
        let bin_len = self.bin.len().next_multiple_of(4);
        let total = 12 + 8 + json_len + if self.bin.is_empty() { 0 } else { 8 + bin_len };
        let total32 = u32::try_from(total).ok()?;
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&total32.to_le_bytes());
        out.extend_from_slice(&(json_len as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json);
        out.resize(out.len() + json_len - json.len(), b' ');
        if !self.bin.is_empty() {
            out.extend_from_slice(&(bin_len as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&self.bin);
            out.resize(out.len() + bin_len - self.bin.len(), 0);
        }
        Some(out)
    }
}

fn syntax(format: MeshFormat, message: String) -> ReadError {
    ReadError {
        format,
        kind: ReadErrorKind::Syntax,
        location: None,
        message,
    }
}

fn too_large(format: MeshFormat) -> ReadError {
    ReadError {
        format,
        kind: ReadErrorKind::TooLarge {
            limit: u32::MAX as usize,
        },
        location: None,
        message: "the output would exceed the 4 GiB a GLB file can hold".into(),
    }
}

/// Where each input buffer went: `Some(offset)` into the merged buffer 0, or `None` with its
/// new index among the kept buffers without data.
struct BufferMap {
    merged_offset: Vec<Option<u64>>,
    kept_index: Vec<usize>,
}

impl BufferMap {
    /// Re-points an object with `buffer` and `byteOffset` (a buffer view or a meshopt
    /// extension object).
    fn remap(&self, object: &mut Value, format: MeshFormat, what: &str) -> Result<(), ReadError> {
        let b = object
            .get("buffer")
            .and_then(Value::as_u64)
            .and_then(|b| usize::try_from(b).ok())
            .filter(|&b| b < self.merged_offset.len())
            .ok_or_else(|| {
                syntax(
                    format,
                    format!(
                        "{what} refers to buffer {}, which does not exist",
                        object.get("buffer").unwrap_or(&Value::Null)
                    ),
                )
            })?;
        match self.merged_offset[b] {
            Some(base) => {
                let offset = object
                    .get("byteOffset")
                    .and_then(Value::as_u64)
                    .unwrap_or(0);
                object["buffer"] = json!(0);
                object["byteOffset"] = json!(base + offset);
            }
            None => object["buffer"] = json!(self.kept_index[b]),
        }
        Ok(())
    }
}

/// Copies every buffer with data into `out.bin`, re-points the buffer views, and leaves in
/// `out.doc["buffers"]` the kept buffers without data (buffer 0 is added by the caller).
fn merge_buffers(
    out: &mut Builder,
    container: &Container,
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Result<(), ReadError> {
    let format = container.format;
    let buffers = match out.doc.remove("buffers") {
        None => Vec::new(),
        Some(Value::Array(b)) => b,
        Some(_) => return Err(syntax(format, "'buffers' is not an array".into())),
    };
    let mut map = BufferMap {
        merged_offset: vec![None; buffers.len()],
        kept_index: vec![0; buffers.len()],
    };
    let mut kept = Vec::new();
    for (i, buffer) in buffers.into_iter().enumerate() {
        let uri = match buffer.get("uri") {
            None => None,
            Some(Value::String(s)) => Some(s.as_str()),
            Some(_) => {
                return Err(syntax(
                    format,
                    format!("buffer {i} has a uri that is not a string"),
                ));
            }
        };
        let byte_length = buffer
            .get("byteLength")
            .and_then(Value::as_u64)
            .ok_or_else(|| syntax(format, format!("buffer {i} has no valid byteLength")))?;
        match load_buffer(container, i, uri, byte_length, resources)? {
            Some(data) => map.merged_offset[i] = Some(out.append(&data) as u64),
            None => {
                kept.push(buffer);
                map.kept_index[i] = kept.len(); // after the merged buffer 0
            }
        }
    }
    for (v, view) in out.array("bufferViews").iter_mut().enumerate() {
        map.remap(view, format, &format!("bufferView {v}"))?;
        for ext in MESHOPT_EXTENSIONS {
            if let Some(e) = view.pointer_mut(&format!("/extensions/{ext}")) {
                map.remap(e, format, &format!("bufferView {v} ({ext})"))?;
            }
        }
    }
    out.doc.insert("buffers".into(), Value::Array(kept));
    Ok(())
}

/// Embeds images given by `data:` URIs or uploaded files whose media type is known.
fn embed_images(
    out: &mut Builder,
    format: MeshFormat,
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Result<(), ReadError> {
    let image_count = out
        .doc
        .get("images")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    for k in 0..image_count {
        let image = &out.doc["images"][k];
        let Some(uri) = image.get("uri").and_then(Value::as_str) else {
            continue;
        };
        let (data, uri_mime) = match decode_data_uri(uri) {
            Some(Ok(d)) => (d.data, d.mime_type),
            Some(Err(why)) => return Err(syntax(format, format!("image {k}: {why}"))),
            None => match lookup_resource(uri, resources) {
                Some(data) => (data, None),
                None => {
                    // Not uploaded: a white placeholder keeps the GLB self-contained and valid
                    // (and shows the vertex colours unmodulated); the uri goes into extras.
                    let uri = uri.to_string();
                    let view = out.view(&WHITE_PNG, None, None);
                    let image = out.doc["images"][k]
                        .as_object_mut()
                        .expect("an image object");
                    image.remove("uri");
                    image.insert("bufferView".into(), json!(view));
                    image.insert("mimeType".into(), json!("image/png"));
                    let extras = image.entry("extras").or_insert_with(|| json!({}));
                    if let Some(extras) = extras.as_object_mut() {
                        extras.insert("beltrami_missing_uri".into(), json!(uri));
                    }
                    continue;
                }
            },
        };
        let mime = image
            .get("mimeType")
            .and_then(Value::as_str)
            .map(str::to_string)
            .or_else(|| sniff_image_mime_type(&data).map(str::to_string))
            .or(uri_mime.filter(|m| m.starts_with("image/")));
        let Some(mime) = mime else {
            continue; // unknown media type: an embedded image needs one, keep the uri
        };
        let view = out.view(&data, None, None);
        let image = out.doc["images"][k]
            .as_object_mut()
            .expect("an image object");
        image.remove("uri");
        image.insert("bufferView".into(), json!(view));
        image.insert("mimeType".into(), json!(mime));
    }
    Ok(())
}

/// Checks the per-mesh inputs against `meshes`; panics on a mismatch (a caller bug).
fn check_inputs(
    meshes: &GltfMeshes,
    attributes_per_mesh: &[Vec<VertexAttribute>],
    color: Option<&[ColorBy]>,
) {
    assert_eq!(
        attributes_per_mesh.len(),
        meshes.meshes.len(),
        "augment_gltf: one attribute list per GltfMesh"
    );
    if let Some(c) = color {
        assert_eq!(
            c.len(),
            meshes.meshes.len(),
            "augment_gltf: one ColorBy per GltfMesh"
        );
    }
    for (k, (m, attributes)) in meshes.meshes.iter().zip(attributes_per_mesh).enumerate() {
        let n = m.mesh.positions.len();
        for a in attributes {
            assert!(
                a.components == 1 || a.components == 3,
                "attribute {} of mesh {k}: components must be 1 or 3",
                a.name
            );
            assert_eq!(
                a.values.len(),
                n * a.components,
                "attribute {} of mesh {k}: {} values for {n} vertices",
                a.name,
                a.values.len()
            );
        }
        if let Some(c) = color {
            assert_eq!(
                c[k].values.len(),
                n,
                "ColorBy of mesh {k}: {} values for {n} vertices",
                c[k].values.len()
            );
        }
    }
}

/// The input document as GLB, with per-vertex attributes and optionally a false-colour
/// `COLOR_0` added to every triangle primitive in `meshes` (see the module docs).
///
/// `document_bytes` and `resources` must be what `meshes` was read from; `attributes_per_mesh`
/// and `color` have one entry per [`GltfMeshes::meshes`] entry, with values in that mesh's
/// concatenated vertex order.
///
/// # Errors
/// Those of reading the document: a malformed container, a buffer that was not uploaded
/// (every buffer is needed now, not only those of triangle primitives), and `TooLarge` when
/// the output would not fit in a GLB (4 GiB).
///
/// # Panics
/// If the inputs do not match `meshes` (counts, lengths, components other than 1 or 3), or
/// `meshes` does not describe this document (a primitive or POSITION accessor differs).
pub fn augment_gltf(
    document_bytes: &[u8],
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
    meshes: &GltfMeshes,
    attributes_per_mesh: &[Vec<VertexAttribute>],
    color: Option<&[ColorBy]>,
) -> Result<Vec<u8>, ReadError> {
    check_inputs(meshes, attributes_per_mesh, color);
    let (mut out, format) = open_document(document_bytes, resources)?;

    let mut plot_material = None;
    for (k, gm) in meshes.meshes.iter().enumerate() {
        let attributes = &attributes_per_mesh[k];
        let with_valid: Vec<bool> = attributes
            .iter()
            .map(|a| a.values.iter().any(|x| !x.is_finite()))
            .collect();
        let colors = color.map(|c| vertex_colors(&c[k]));
        // (first_vertex, vertex_count) -> the accessors written for it.
        let mut written: Vec<((usize, usize), Semantics)> = Vec::new();
        for range in &gm.primitives {
            let key = (range.first_vertex, range.vertex_count);
            let m = gm.mesh_index;
            let p = range.primitive_index;
            let pointer = format!("/meshes/{m}/primitives/{p}");
            let position = out
                .doc
                .get("meshes")
                .and_then(|v| v.pointer(&format!("/{m}/primitives/{p}/attributes/POSITION")));
            assert_eq!(
                position.and_then(Value::as_u64),
                Some(range.position_accessor as u64),
                "augment_gltf: {pointer} is not what `meshes` was read from"
            );
            if range.vertex_count == 0 {
                continue; // an accessor needs count >= 1
            }
            let semantics = match written.iter().find(|(r, _)| *r == key) {
                Some((_, s)) => s.clone(),
                None => {
                    let (first, n) = key;
                    let mut s = Vec::new();
                    for (a, valid) in attributes.iter().zip(&with_valid) {
                        let c = a.components;
                        s.extend(out.attribute(
                            &a.name,
                            c,
                            &a.values[first * c..(first + n) * c],
                            *valid,
                        ));
                    }
                    if let Some(colors) = &colors {
                        s.push(out.colors(&colors[first..first + n]));
                    }
                    written.push((key, s.clone()));
                    s
                }
            };
            let needs_material = colors.is_some()
                && out.doc["meshes"][m]["primitives"][p]
                    .get("material")
                    .is_none();
            if needs_material {
                let material = *plot_material.get_or_insert_with(|| out.plot_material());
                out.doc["meshes"][m]["primitives"][p]["material"] = json!(material);
            }
            let primitive_attributes = out.doc["meshes"][m]["primitives"][p]["attributes"]
                .as_object_mut()
                .expect("attributes is an object: it has POSITION");
            for (name, accessor) in semantics {
                primitive_attributes.insert(name, json!(accessor));
            }
        }
    }

    finish_glb(out, format)
}

/// The input document as a [`Builder`] with every buffer merged into the binary buffer and
/// every image embedded (see the module docs), and the input's format.
pub(crate) fn open_document(
    document_bytes: &[u8],
    resources: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Result<(Builder, MeshFormat), ReadError> {
    let container = split_container(document_bytes)?;
    let format = container.format;
    let doc = match serde_json::from_slice::<Value>(container.json) {
        Ok(Value::Object(doc)) => doc,
        Ok(_) => return Err(syntax(format, "the glTF JSON is not an object".into())),
        Err(e) => return Err(syntax(format, format!("invalid glTF JSON: {e}"))),
    };
    let mut out = Builder {
        doc,
        bin: Vec::new(),
    };
    merge_buffers(&mut out, &container, resources)?;
    embed_images(&mut out, format, resources)?;
    Ok((out, format))
}

/// Puts the merged buffer first in `buffers` and writes the GLB file; `TooLarge` past 4 GiB.
pub(crate) fn finish_glb(mut out: Builder, format: MeshFormat) -> Result<Vec<u8>, ReadError> {
    if out.bin.is_empty() {
        out.bin.extend_from_slice(&[0; 4]); // a buffer needs byteLength >= 1
    }
    let merged = json!({"byteLength": out.bin.len()});
    out.array("buffers").insert(0, merged);
    out.glb().ok_or_else(|| too_large(format))
}

/// A unit normal for every vertex: `normals[v]` normalised where it is finite and not zero,
/// else the area-weighted normal of the triangles around `v`, else +Z.
fn unit_normals(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    normals: &[[f32; 3]],
) -> Vec<[f32; 3]> {
    let normalise = |n: [f64; 3]| -> Option<[f32; 3]> {
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        (len.is_finite() && len > 1e-30).then(|| n.map(|c| (c / len) as f32))
    };
    let mut out: Vec<Option<[f32; 3]>> = normals
        .iter()
        .map(|n| normalise(n.map(f64::from)))
        .collect();
    if out.iter().any(Option::is_none) {
        let mut sums = vec![[0.0f64; 3]; positions.len()];
        for t in triangles {
            let [a, b, c] = t.map(|v| positions[v as usize].map(f64::from));
            let (u, w) = (
                [0, 1, 2].map(|k| b[k] - a[k]),
                [0, 1, 2].map(|k| c[k] - a[k]),
            );
            let n = [
                u[1] * w[2] - u[2] * w[1],
                u[2] * w[0] - u[0] * w[2],
                u[0] * w[1] - u[1] * w[0],
            ];
            for &v in t {
                for k in 0..3 {
                    sums[v as usize][k] += n[k];
                }
            }
        }
        for (v, n) in out.iter_mut().enumerate() {
            if n.is_none() {
                *n = normalise(sums[v]);
            }
        }
    }
    out.into_iter()
        .map(|n| n.unwrap_or([0.0, 0.0, 1.0]))
        .collect()
}

/// A minimal valid GLB for a mesh that was not glTF: one scene, one node, one mesh with one
/// triangle primitive (POSITION with min/max, optional NORMAL, u32 indices, the attributes
/// and, with `color`, `COLOR_0`) and the plot material. Attributes follow the same rules as in
/// [`augment_gltf`] (NaN written as 0 plus `<NAME>_VALID`).
///
/// Positions are written as f32; non-finite ones (which a validated mesh never has) as 0.
/// Normals that are not finite or zero are replaced by the area-weighted triangle normal (glTF
/// requires unit normals). Without vertices the document has no scene; without triangles the
/// vertices are written as POINTS.
///
/// # Panics
/// If an attribute, `color` or `normals` does not have one entry per vertex, if an index is out
/// of range, or if the output would exceed 4 GiB.
pub fn mesh_to_glb(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    attributes: &[VertexAttribute],
    color: Option<&ColorBy>,
    normals: Option<&[[f32; 3]]>,
) -> Vec<u8> {
    let n = positions.len();
    for a in attributes {
        assert!(
            a.components == 1 || a.components == 3,
            "attribute {}: components must be 1 or 3",
            a.name
        );
        assert_eq!(
            a.values.len(),
            n * a.components,
            "attribute {}: one entry per vertex",
            a.name
        );
    }
    assert!(
        color.is_none_or(|c| c.values.len() == n),
        "ColorBy: one value per vertex"
    );
    assert!(
        normals.is_none_or(|v| v.len() == n),
        "normals: one per vertex"
    );
    assert!(
        triangles.iter().flatten().all(|&v| (v as usize) < n),
        "a triangle index is out of range"
    );

    let mut out = Builder {
        doc: Map::new(),
        bin: Vec::new(),
    };
    out.doc.insert(
        "asset".into(),
        json!({"version": "2.0", "generator": concat!("beltrami ", env!("CARGO_PKG_VERSION"))}),
    );
    if n == 0 {
        return out.glb().expect("tiny"); // `asset` alone is a valid glTF document
    }
    out.doc.insert("scene".into(), json!(0));
    let p32: Vec<[f32; 3]> = positions
        .iter()
        .map(|p| p.map(|c| if c.is_finite() { c as f32 } else { 0.0 }))
        .collect();
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in &p32 {
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    let bytes: Vec<u8> = p32.iter().flatten().flat_map(|c| c.to_le_bytes()).collect();
    let position = out.accessor(
        &bytes,
        None,
        Some(ARRAY_BUFFER),
        json!({"componentType": FLOAT, "count": n, "type": "VEC3", "min": min, "max": max}),
    );
    let mut attrs = Map::new();
    attrs.insert("POSITION".into(), json!(position));
    if let Some(normals) = normals {
        let unit = unit_normals(&p32, triangles, normals);
        let bytes: Vec<u8> = unit
            .iter()
            .flatten()
            .flat_map(|c| c.to_le_bytes())
            .collect();
        let a = out.accessor(
            &bytes,
            None,
            Some(ARRAY_BUFFER),
            json!({"componentType": FLOAT, "count": n, "type": "VEC3"}),
        );
        attrs.insert("NORMAL".into(), json!(a));
    }
    for a in attributes {
        let valid = a.values.iter().any(|x| !x.is_finite());
        for (name, accessor) in out.attribute(&a.name, a.components, &a.values, valid) {
            attrs.insert(name, json!(accessor));
        }
    }
    if let Some(c) = color {
        let (name, accessor) = out.colors(&vertex_colors(c));
        attrs.insert(name, json!(accessor));
    }
    let material = out.plot_material();
    let mut primitive = json!({"attributes": attrs, "material": material});
    if triangles.is_empty() {
        primitive["mode"] = json!(0);
    } else {
        let bytes: Vec<u8> = triangles
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let indices = out.accessor(
            &bytes,
            None,
            Some(ELEMENT_ARRAY_BUFFER),
            json!({"componentType": UNSIGNED_INT, "count": 3 * triangles.len(), "type": "SCALAR"}),
        );
        primitive["indices"] = json!(indices);
    }
    out.push("meshes", json!({"name": "mesh", "primitives": [primitive]}));
    out.push("nodes", json!({"name": "mesh", "mesh": 0}));
    out.push("scenes", json!({"nodes": [0]}));
    let merged = json!({"byteLength": out.bin.len()});
    out.push("buffers", merged);
    out.glb().expect("the mesh fits in a GLB file (4 GiB)")
}

/// A minimal GLB of a mesh that did not come as glTF ([`mesh_to_glb`]: one
/// scene, node, mesh and triangle primitive, POSITION with min/max, u32 indices) with unit
/// NORMALs computed on the welded geometry
/// ([`crate::formats::gltf::welded_vertex_normals`]), so that copies of a vertex (an STL
/// soup's corners, an OBJ's seams) shade as one smooth surface.
///
/// # Errors
/// A coordinate that is not finite or outside the `f32` range, an index out of range, or a
/// mesh beyond the 4 GiB of a GLB file.
pub fn mesh_glb(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<Vec<u8>, MeshWriteError> {
    check_mesh(positions, triangles, Precision::F32, None)?;
    // 12 bytes per position, 12 per normal, 12 per triangle, and the JSON.
    let estimate = 24 * positions.len() as u64 + 12 * triangles.len() as u64 + 4096;
    if estimate > u32::MAX as u64 {
        return Err(MeshWriteError::TooLarge(
            "a GLB file holds at most 4 GiB".into(),
        ));
    }
    let normals: Vec<[f32; 3]> =
        crate::formats::gltf::positions::welded_vertex_normals(positions, triangles)
            .iter()
            .map(|n| n.map(|c| c as f32))
            .collect();
    Ok(mesh_to_glb(positions, triangles, &[], None, Some(&normals)))
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;
    use crate::formats::ReadLimits;
    use crate::formats::gltf::test_docs::{DocBuilder, SQUARE, no_resources, square_doc};
    use crate::formats::gltf::{GltfMesh, read_gltf};

    fn read(bytes: &[u8], resources: &dyn Fn(&str) -> Option<Vec<u8>>) -> GltfMeshes {
        read_gltf(bytes, resources, &ReadLimits::default()).unwrap()
    }

    fn scalar(name: &str, values: &[f32]) -> VertexAttribute {
        VertexAttribute {
            name: name.into(),
            components: 1,
            values: values.to_vec(),
        }
    }

    /// The JSON document of a GLB.
    fn json_of(glb: &[u8]) -> Value {
        let c = split_container(glb).unwrap();
        assert_eq!(c.format, MeshFormat::Glb);
        serde_json::from_slice(c.json).unwrap()
    }

    /// The accessor's elements, read by the gltf crate.
    fn values<T: gltf::accessor::Item>(g: &gltf::Gltf, accessor: u64) -> Vec<T> {
        let a = g.accessors().nth(accessor as usize).unwrap();
        let blob = g.blob.as_deref().unwrap();
        gltf::accessor::Iter::<T>::new(a, |_| Some(blob))
            .unwrap()
            .collect()
    }

    fn attribute_of(doc: &Value, mesh: usize, primitive: usize, name: &str) -> Option<u64> {
        doc["meshes"][mesh]["primitives"][primitive]["attributes"][name].as_u64()
    }

    /// Writes `glb` to `$BELTRAMI_GLTF_OUT_DIR/<name>.glb` when that is set (for checking the
    /// outputs with the Khronos validator).
    fn save(name: &str, glb: &[u8]) {
        if let Some(dir) = std::env::var_os("BELTRAMI_GLTF_OUT_DIR") {
            let dir = std::path::PathBuf::from(dir);
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(dir.join(format!("{name}.glb")), glb).unwrap();
        }
    }

    #[test]
    fn viridis_ends_and_linear_conversion() {
        assert_eq!(colormap_viridis_srgb(0.0), VIRIDIS[0]);
        assert_eq!(colormap_viridis_srgb(1.0), VIRIDIS[255]);
        assert_eq!(colormap_viridis_srgb(-3.0), VIRIDIS[0]);
        assert_eq!(colormap_viridis_srgb(f64::NAN), colormap_viridis_srgb(0.5));
        let mid = colormap_viridis_srgb(0.5);
        let expected = [0, 1, 2].map(|k| (VIRIDIS[127][k] + VIRIDIS[128][k]) / 2.0);
        for k in 0..3 {
            assert!((mid[k] - expected[k]).abs() < 1e-6);
        }
        // Dark purple end: sRGB 0.267 -> linear 0.058; the yellow end stays bright.
        let lin = colormap_viridis(0.0);
        assert!((lin[0] - 0.058_1).abs() < 1e-3, "{lin:?}");
        assert!(colormap_viridis(1.0)[0] > 0.98);
        assert!((srgb_to_linear(0.5) - UNDEFINED_GREY[0]).abs() < 1e-6);
        // Perceptual ordering: luminance increases monotonically along viridis.
        let luminance = |c: [f32; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        let l: Vec<f32> = (0..=100)
            .map(|i| luminance(colormap_viridis(i as f64 / 100.0)))
            .collect();
        assert!(l.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn color_range_is_the_2nd_to_98th_percentile() {
        let v: Vec<f64> = (1..=100)
            .map(f64::from)
            .chain([f64::NAN, f64::INFINITY])
            .collect();
        let (lo, hi) = color_range(&v).unwrap();
        assert!(
            (lo - 2.98).abs() < 1e-12 && (hi - 98.02).abs() < 1e-12,
            "{lo} {hi}"
        );
        assert_eq!(color_range(&[f64::NAN]), None);
        assert_eq!(color_range(&[5.0]), Some((5.0, 5.0)));

        let c = vertex_colors(&ColorBy {
            values: vec![0.0, 10.0, 5.0, f64::NAN, 99.0],
            range: Some((0.0, 10.0)),
        });
        let rgb = |t: f64| {
            let [r, g, b] = colormap_viridis(t);
            [r, g, b, 1.0]
        };
        let grey = [UNDEFINED_GREY[0], UNDEFINED_GREY[1], UNDEFINED_GREY[2], 1.0];
        assert_eq!(c, vec![rgb(0.0), rgb(1.0), rgb(0.5), grey, rgb(1.0)]);
        let flat = vertex_colors(&ColorBy {
            values: vec![3.0, 3.0, f64::NAN],
            range: None,
        });
        assert_eq!(flat[0], rgb(0.5));
        assert_eq!(flat[2][..3], UNDEFINED_GREY);
        // A reversed range reverses the map.
        let reversed = vertex_colors(&ColorBy {
            values: vec![0.0],
            range: Some((10.0, 0.0)),
        });
        assert_eq!(reversed[0], rgb(1.0));
    }

    #[test]
    fn augmented_glb_keeps_the_document_and_adds_attributes() {
        let mut b = square_doc();
        b.doc["nodes"][0]["translation"] = json!([1.0, 2.0, 3.0]);
        b.doc["nodes"][0]["extras"] = json!({"keep": "me"});
        b.doc["extensionsUsed"] = json!(["KHR_materials_unlit"]);
        b.doc["materials"][0]["extensions"] = json!({"KHR_materials_unlit": {}});
        let input = b.glb();
        let meshes = read(&input, &no_resources);
        let attrs = vec![vec![
            scalar("_MEAN_CURVATURE", &[0.5, f32::NAN, 1.5, 2.0]),
            VertexAttribute {
                name: "DIRECTION".into(),
                components: 3,
                values: (0..12).map(|i| i as f32).collect(),
            },
        ]];
        let color = [ColorBy {
            values: vec![0.0, 1.0, f64::NAN, 2.0],
            range: Some((0.0, 2.0)),
        }];
        let out = augment_gltf(&input, &no_resources, &meshes, &attrs, Some(&color)).unwrap();
        save("unit-square-augmented", &out);

        // The gltf crate reads it with full validation.
        let g = gltf::Gltf::from_slice(&out).unwrap();
        let doc = json_of(&out);
        let before: Value = serde_json::from_slice(split_container(&input).unwrap().json).unwrap();
        for key in [
            "nodes",
            "scenes",
            "scene",
            "materials",
            "asset",
            "extensionsUsed",
        ] {
            assert_eq!(doc[key], before[key], "{key} unchanged");
        }
        assert_eq!(
            doc["accessors"][0], before["accessors"][0],
            "POSITION accessor unchanged"
        );
        assert_eq!(doc["meshes"][0]["primitives"][0]["material"], json!(0));
        assert_eq!(doc["buffers"].as_array().unwrap().len(), 1);
        assert!(doc["buffers"][0].get("uri").is_none());

        let mc = attribute_of(&doc, 0, 0, "_MEAN_CURVATURE").unwrap();
        assert_eq!(
            values::<f32>(&g, mc),
            vec![0.5, 0.0, 1.5, 2.0],
            "NaN written as 0"
        );
        let valid = attribute_of(&doc, 0, 0, "_MEAN_CURVATURE_VALID").unwrap();
        assert_eq!(values::<u8>(&g, valid), vec![1, 0, 1, 1]);
        assert_eq!(
            doc["bufferViews"][doc["accessors"][valid as usize]["bufferView"]
                .as_u64()
                .unwrap() as usize]["byteStride"],
            json!(4)
        );
        let dir = attribute_of(&doc, 0, 0, "_DIRECTION").unwrap();
        assert_eq!(values::<[f32; 3]>(&g, dir)[3], [9.0, 10.0, 11.0]);
        assert!(attribute_of(&doc, 0, 0, "_DIRECTION_VALID").is_none());
        let c0 = attribute_of(&doc, 0, 0, "COLOR_0").unwrap();
        let colors = values::<[f32; 4]>(&g, c0);
        assert_eq!(colors, vertex_colors(&color[0]));
        assert_eq!(colors[2][..3], UNDEFINED_GREY);

        // Read back: POSITION and triangles as before.
        let again = read(&out, &no_resources);
        assert_eq!(again, meshes);
        // Every new accessor is 4-byte aligned in the buffer.
        for a in doc["accessors"].as_array().unwrap() {
            let v = &doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
            assert_eq!(v["byteOffset"].as_u64().unwrap_or(0) % 4, 0);
        }
    }

    #[test]
    fn external_buffers_and_images_are_embedded() {
        let mut b = square_doc();
        b.doc["images"] = json!([{"uri": "tex.png"}, {"uri": "missing.png"}, {"uri": "data:image/jpeg;base64,/9j/4AAQ"}]);
        b.doc["textures"] = json!([{"source": 0}, {"source": 1}, {"source": 2}]);
        b.doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": 0});
        let gltf_bytes = b.gltf_external("square.bin");
        let bin = b.bin.clone();
        let png = WHITE_PNG.to_vec();
        let png2 = png.clone();
        let resources = move |uri: &str| match uri {
            "square.bin" => Some(bin.clone()),
            "tex.png" => Some(png2.clone()),
            _ => None,
        };
        let meshes = read(&gltf_bytes, &resources);
        let attrs = vec![vec![scalar("_K", &[1.0; 4])]];
        let out = augment_gltf(&gltf_bytes, &resources, &meshes, &attrs, None).unwrap();
        save("unit-external-images", &out);
        let doc = json_of(&out);
        let g = gltf::Gltf::from_slice(&out).unwrap();
        let image = &doc["images"][0];
        assert!(image.get("uri").is_none());
        assert_eq!(image["mimeType"], json!("image/png"));
        let view = g
            .views()
            .nth(image["bufferView"].as_u64().unwrap() as usize)
            .unwrap();
        let blob = g.blob.as_deref().unwrap();
        assert_eq!(
            &blob[view.offset()..view.offset() + view.length()],
            &png[..]
        );
        let missing = &doc["images"][1];
        assert!(missing.get("uri").is_none());
        assert_eq!(
            missing["extras"]["beltrami_missing_uri"],
            json!("missing.png"),
            "not uploaded"
        );
        assert_eq!(missing["mimeType"], json!("image/png"));
        assert_eq!(doc["images"][2]["mimeType"], json!("image/jpeg"));
        assert_eq!(read(&out, &no_resources), meshes);

        // A buffer that was not uploaded is an error naming it.
        let e = augment_gltf(&gltf_bytes, &no_resources, &meshes, &attrs, None).unwrap_err();
        assert_eq!(
            e.message,
            "buffer 0 refers to 'square.bin', which was not uploaded"
        );
    }

    #[test]
    fn primitives_sharing_positions_share_attribute_accessors() {
        let mut b = DocBuilder::new();
        let p = b.positions(&SQUARE);
        let i0 = b.indices_u16(&[0, 1, 2]);
        let i1 = b.indices_u16(&[0, 2, 3]);
        let q = b.positions(&[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]);
        let l = b.indices_u16(&[0, 1]);
        b.mesh(
            "shared",
            vec![
                json!({"attributes": {"POSITION": p}, "indices": i0}),
                json!({"attributes": {"POSITION": p}, "indices": i1, "material": 0}),
                json!({"attributes": {"POSITION": q}}),
                json!({"attributes": {"POSITION": q}, "indices": l, "mode": 1}),
            ],
        );
        let input = b.gltf_data_uri();
        let meshes = read(&input, &no_resources);
        let m: &GltfMesh = &meshes.meshes[0];
        assert_eq!(m.mesh.positions.len(), 7);
        let v: Vec<f32> = (0..7).map(|v| v as f32).collect();
        let color = [ColorBy {
            values: (0..7).map(f64::from).collect(),
            range: None,
        }];
        let out = augment_gltf(
            &input,
            &no_resources,
            &meshes,
            &[vec![scalar("_V", &v)]],
            Some(&color),
        )
        .unwrap();
        save("unit-shared-positions-lines", &out);
        let doc = json_of(&out);
        let g = gltf::Gltf::from_slice(&out).unwrap();
        let a0 = attribute_of(&doc, 0, 0, "_V").unwrap();
        assert_eq!(attribute_of(&doc, 0, 1, "_V"), Some(a0));
        assert_eq!(values::<f32>(&g, a0), vec![0.0, 1.0, 2.0, 3.0]);
        let a2 = attribute_of(&doc, 0, 2, "_V").unwrap();
        assert_eq!(values::<f32>(&g, a2), vec![4.0, 5.0, 6.0]);
        assert!(
            attribute_of(&doc, 0, 3, "_V").is_none(),
            "the LINES primitive is left alone"
        );
        assert!(attribute_of(&doc, 0, 3, "COLOR_0").is_none());
        // Primitives without a material get the plot material; the one with "red" keeps it.
        let plot = doc["meshes"][0]["primitives"][0]["material"]
            .as_u64()
            .unwrap();
        assert_eq!(
            doc["materials"][plot as usize]["pbrMetallicRoughness"]["metallicFactor"],
            json!(0.0)
        );
        assert_eq!(doc["meshes"][0]["primitives"][1]["material"], json!(0));
        assert!(doc["meshes"][0]["primitives"][3].get("material").is_none());
    }

    #[test]
    fn an_existing_color_0_is_replaced_and_quantization_stays_required() {
        let mut b = DocBuilder::new();
        b.doc["extensionsUsed"] = json!(["KHR_mesh_quantization"]);
        b.doc["extensionsRequired"] = json!(["KHR_mesh_quantization"]);
        let raw: Vec<u8> = [[0i16, 0, 0, 0], [100, 0, 0, 0], [0, 100, 0, 0]]
            .iter()
            .flatten()
            .flat_map(|c| c.to_le_bytes())
            .collect();
        let v = b.view(&raw, Some(8));
        let p = b.accessor(json!({"bufferView": v, "componentType": 5122, "count": 3, "type": "VEC3", "min": [0,0,0], "max": [100,100,0]}));
        let cv = b.view(&[255u8; 12], None);
        let c = b.accessor(json!({"bufferView": cv, "componentType": 5121, "normalized": true, "count": 3, "type": "VEC4"}));
        b.mesh(
            "quantized",
            vec![json!({"attributes": {"POSITION": p, "COLOR_0": c}, "material": 0})],
        );
        let input = b.glb();
        let meshes = read(&input, &no_resources);
        assert_eq!(meshes.meshes[0].mesh.positions[1], [100.0, 0.0, 0.0]);
        let color = [ColorBy {
            values: vec![1.0, 2.0, 3.0],
            range: None,
        }];
        let out = augment_gltf(&input, &no_resources, &meshes, &[vec![]], Some(&color)).unwrap();
        save("unit-quantized-color-replaced", &out);
        let doc = json_of(&out);
        assert_eq!(doc["extensionsRequired"], json!(["KHR_mesh_quantization"]));
        let c0 = attribute_of(&doc, 0, 0, "COLOR_0").unwrap();
        assert_ne!(c0, c as u64);
        assert_eq!(doc["accessors"][c0 as usize]["type"], json!("VEC4"));
        assert_eq!(doc["accessors"][c0 as usize]["componentType"], json!(FLOAT));
        let g = gltf::Gltf::from_slice_without_validation(&out).unwrap();
        assert_eq!(values::<[f32; 4]>(&g, c0), vertex_colors(&color[0]));
        assert_eq!(read(&out, &no_resources), meshes);
    }

    #[test]
    fn buffers_are_merged_and_views_repointed() {
        // Two buffers (data URIs), a meshopt-style view extension pointing into buffer 1, and a
        // data-less fallback buffer, which is kept.
        let mut b = square_doc();
        let mut doc = b.gltf_data_uri();
        let mut v: Value = serde_json::from_slice(&doc).unwrap();
        let uri0 = v["buffers"][0]["uri"].clone();
        v["buffers"] = json!([
            {"byteLength": 3, "uri": "data:;base64,AAEC"},
            {"byteLength": b.bin.len(), "uri": uri0},
            {"byteLength": 100, "extensions": {"EXT_meshopt_compression": {"fallback": true}}},
        ]);
        for view in v["bufferViews"].as_array_mut().unwrap() {
            view["buffer"] = json!(1);
        }
        v["bufferViews"].as_array_mut().unwrap().push(json!({
            "buffer": 2, "byteLength": 100,
            "extensions": {"EXT_meshopt_compression": {"buffer": 1, "byteOffset": 4, "byteLength": 8, "byteStride": 4, "count": 2, "mode": "ATTRIBUTES"}}
        }));
        v["extensionsUsed"] = json!(["EXT_meshopt_compression"]);
        doc = serde_json::to_vec(&v).unwrap();
        b.bin.clear();
        let meshes = read(&doc, &no_resources);
        let out = augment_gltf(
            &doc,
            &no_resources,
            &meshes,
            &[vec![scalar("_A", &[1.0; 4])]],
            None,
        )
        .unwrap();
        save("unit-merged-buffers", &out);
        let o = json_of(&out);
        assert_eq!(o["buffers"].as_array().unwrap().len(), 2);
        assert_eq!(
            o["buffers"][1], v["buffers"][2],
            "the data-less buffer is kept"
        );
        assert_eq!(o["bufferViews"][0]["buffer"], json!(0));
        assert_eq!(
            o["bufferViews"][0]["byteOffset"],
            json!(4),
            "buffer 1 starts after buffer 0's 3 bytes, aligned"
        );
        assert_eq!(o["bufferViews"][2]["buffer"], json!(1));
        assert_eq!(
            o["bufferViews"][2]["extensions"]["EXT_meshopt_compression"]["buffer"],
            json!(0)
        );
        assert_eq!(
            o["bufferViews"][2]["extensions"]["EXT_meshopt_compression"]["byteOffset"],
            json!(8)
        );
        assert_eq!(read(&out, &no_resources), meshes);
    }

    #[test]
    fn strips_fans_sparse_interleaved_and_non_indexed_documents_augment() {
        let mut b = DocBuilder::new();
        let strip = b.positions(&[
            [0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
        ]);
        b.mesh(
            "strip",
            vec![json!({"attributes": {"POSITION": strip}, "mode": 5})],
        );
        let fan = b.positions(&SQUARE);
        let fi = b.indices_u8(&[0, 1, 2, 3]);
        b.mesh(
            "fan",
            vec![json!({"attributes": {"POSITION": fan}, "indices": fi, "mode": 6})],
        );
        let mut interleaved = Vec::new();
        for p in SQUARE {
            for c in p.into_iter().chain([0.0, 0.0, 1.0]) {
                interleaved.extend_from_slice(&c.to_le_bytes());
            }
        }
        let v = b.view(&interleaved, Some(24));
        let ip = b.accessor(json!({"bufferView": v, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}));
        let inn = b.accessor(json!({"bufferView": v, "byteOffset": 12, "componentType": 5126, "count": 4, "type": "VEC3"}));
        let ii = b.indices_u16(&[0, 1, 2, 0, 2, 3]);
        b.mesh(
            "interleaved",
            vec![json!({"attributes": {"POSITION": ip, "NORMAL": inn}, "indices": ii})],
        );
        let si = b.view(&2u32.to_le_bytes(), None);
        let sv = b.view(
            &[0.0f32, 0.0, 1.0]
                .iter()
                .flat_map(|c| c.to_le_bytes())
                .collect::<Vec<_>>(),
            None,
        );
        let sparse = b.accessor(json!({
            "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [0, 0, 1],
            "sparse": {"count": 1, "indices": {"bufferView": si, "componentType": 5125}, "values": {"bufferView": sv}}
        }));
        b.mesh("sparse", vec![json!({"attributes": {"POSITION": sparse}})]);
        for (name, input) in [("glb", b.glb()), ("data-uri", b.gltf_data_uri())] {
            let meshes = read(&input, &no_resources);
            assert_eq!(meshes.meshes.len(), 4);
            let attrs: Vec<Vec<VertexAttribute>> = meshes
                .meshes
                .iter()
                .map(|m| {
                    vec![scalar(
                        "_I",
                        &(0..m.mesh.positions.len())
                            .map(|v| v as f32)
                            .collect::<Vec<_>>(),
                    )]
                })
                .collect();
            let colors: Vec<ColorBy> = meshes
                .meshes
                .iter()
                .map(|m| ColorBy {
                    values: m.mesh.positions.iter().map(|p| p[0]).collect(),
                    range: None,
                })
                .collect();
            let out = augment_gltf(&input, &no_resources, &meshes, &attrs, Some(&colors)).unwrap();
            save(&format!("unit-modes-{name}"), &out);
            let g = gltf::Gltf::from_slice(&out).unwrap();
            let doc = json_of(&out);
            for m in 0..4 {
                let a = attribute_of(&doc, m, 0, "_I").unwrap();
                let n = meshes.meshes[m].mesh.positions.len();
                assert_eq!(
                    values::<f32>(&g, a),
                    (0..n).map(|v| v as f32).collect::<Vec<_>>()
                );
            }
            assert_eq!(read(&out, &no_resources), meshes, "{name}");
        }
    }

    #[test]
    fn mesh_to_glb_is_valid_and_reads_back() {
        let positions: Vec<[f64; 3]> = SQUARE.iter().map(|p| p.map(f64::from)).collect();
        let triangles = [[0, 1, 2], [0, 2, 3]];
        let normals = [[0.0, 0.0, 2.0], [f32::NAN; 3], [0.0; 3], [0.0, 0.0, 1.0]];
        let attrs = [scalar("_H", &[1.0, 2.0, f32::NAN, 4.0])];
        let color = ColorBy {
            values: vec![1.0, 2.0, 3.0, 4.0],
            range: None,
        };
        let out = mesh_to_glb(&positions, &triangles, &attrs, Some(&color), Some(&normals));
        save("unit-mesh-to-glb", &out);
        let g = gltf::Gltf::from_slice(&out).unwrap();
        let doc = json_of(&out);
        assert_eq!(doc["accessors"][0]["min"], json!([0.0, 0.0, 0.0]));
        assert_eq!(doc["accessors"][0]["max"], json!([1.0, 1.0, 0.0]));
        let n = attribute_of(&doc, 0, 0, "NORMAL").unwrap();
        for v in values::<[f32; 3]>(&g, n) {
            assert_eq!(v, [0.0, 0.0, 1.0]);
        }
        assert!(attribute_of(&doc, 0, 0, "_H_VALID").is_some());
        assert!(attribute_of(&doc, 0, 0, "COLOR_0").is_some());
        let r = read(&out, &no_resources);
        assert_eq!(r.meshes[0].mesh.positions, positions);
        assert_eq!(r.meshes[0].mesh.triangles, triangles.to_vec());

        let points = mesh_to_glb(&positions, &[], &[], None, None);
        save("unit-mesh-to-glb-points", &points);
        assert_eq!(
            json_of(&points)["meshes"][0]["primitives"][0]["mode"],
            json!(0)
        );
        gltf::Gltf::from_slice(&points).unwrap();
        let empty = mesh_to_glb(&[], &[], &[], None, None);
        save("unit-mesh-to-glb-empty", &empty);
        gltf::Gltf::from_slice(&empty).unwrap();
    }

    #[test]
    fn quantities_become_attributes() {
        use crate::engine::{AnalysisParams, TriMesh, analyze_curvature};
        let b = square_doc();
        let meshes = read(&b.glb(), &no_resources);
        let m = &meshes.meshes[0].mesh;
        let analysis = analyze_curvature(
            TriMesh::new(m.positions.clone(), m.triangles.clone()).unwrap(),
            &AnalysisParams::default(),
        )
        .unwrap();
        let h = quantity_attribute(&analysis, Quantity::MeanCurvature).unwrap();
        assert_eq!(h.name, "_MEAN_CURVATURE");
        assert_eq!(h.values.len(), 4);
        let n = quantity_attribute(&analysis, Quantity::Normals).unwrap();
        assert_eq!((n.components, n.values.len()), (3, 12));
        assert!(quantity_attribute(&analysis, Quantity::VertexStatus).is_none());
        assert!(quantity_color(&analysis, Quantity::Normals, None).is_none());
        let c = quantity_color(&analysis, Quantity::GaussianCurvature, None).unwrap();
        let out =
            augment_gltf(&b.glb(), &no_resources, &meshes, &[vec![h, n]], Some(&[c])).unwrap();
        gltf::Gltf::from_slice(&out).unwrap();
    }

    #[test]
    fn shared_samples_augment_and_read_back() {
        use crate::formats::gltf::read::tests::{sample_dir, samples, sibling_resources};
        let Some(dir) = sample_dir() else {
            eprintln!("no shared glTF samples; skipped");
            return;
        };
        let save = std::env::var_os("BELTRAMI_GLTF_OUT_DIR").map(std::path::PathBuf::from);
        let mut augmented = 0;
        for path in samples(&dir) {
            let bytes = std::fs::read(&path).unwrap();
            let resources = sibling_resources(&path);
            let name = path.strip_prefix(&dir).unwrap().display().to_string();
            let Ok(meshes) = read_gltf(&bytes, &resources, &ReadLimits::default()) else {
                continue;
            };
            let attrs: Vec<Vec<VertexAttribute>> = meshes
                .meshes
                .iter()
                .map(|m| {
                    let x: Vec<f32> = m.mesh.positions.iter().map(|p| p[0] as f32).collect();
                    let mut p: Vec<f32> = m
                        .mesh
                        .positions
                        .iter()
                        .flatten()
                        .map(|&c| c as f32)
                        .collect();
                    p[0] = f32::NAN;
                    vec![
                        scalar("_X", &x),
                        VertexAttribute {
                            name: "_P".into(),
                            components: 3,
                            values: p,
                        },
                    ]
                })
                .collect();
            let colors: Vec<ColorBy> = meshes
                .meshes
                .iter()
                .map(|m| ColorBy {
                    values: m.mesh.positions.iter().map(|p| p[1]).collect(),
                    range: None,
                })
                .collect();
            let out = std::panic::catch_unwind(|| {
                augment_gltf(&bytes, &resources, &meshes, &attrs, Some(&colors))
            })
            .unwrap_or_else(|_| panic!("{name}: augment_gltf panicked"));
            let out = match out {
                Ok(out) => out,
                // Documents whose other files (textures, animation buffers) are missing.
                Err(e) if name.starts_with("invalid") => {
                    eprintln!("{name}: {e}");
                    continue;
                }
                Err(e) => panic!("{name}: {e}"),
            };
            augmented += 1;
            let again = read_gltf(&out, &no_resources, &ReadLimits::default())
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(again, meshes, "{name}: geometry changed");
            let g = gltf::Gltf::from_slice_without_validation(&out)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let doc = json_of(&out);
            for m in &meshes.meshes {
                for r in &m.primitives {
                    let x = attribute_of(&doc, m.mesh_index, r.primitive_index, "_X");
                    let x = x.unwrap_or_else(|| panic!("{name}: no _X"));
                    assert_eq!(values::<f32>(&g, x).len(), r.vertex_count, "{name}");
                    assert!(
                        attribute_of(&doc, m.mesh_index, r.primitive_index, "_P_VALID").is_some()
                    );
                    assert!(
                        attribute_of(&doc, m.mesh_index, r.primitive_index, "COLOR_0").is_some()
                    );
                }
            }
            if let Some(dir) = &save {
                std::fs::create_dir_all(dir).unwrap();
                let file = name.replace(['/', '\\'], "__") + ".augmented.glb";
                std::fs::write(dir.join(file), &out).unwrap();
            }
        }
        assert!(augmented > 20, "{augmented} samples augmented");
    }
}
