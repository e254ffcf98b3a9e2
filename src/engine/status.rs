//! Per-vertex status flags: why a value is missing or less reliable.
//!
//! The engine marks an undefined value with NaN internally and always sets the flag that
//! explains it; the output layer turns NaN into `null` (JSON) or keeps NaN (binary formats), so
//! no client ever receives an unexplained hole or a silently wrong number.

/// A set of status flags for one vertex (a bit set; `OK` is the empty set).
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct VertexStatus(u16);

impl VertexStatus {
    /// Every quantity is defined and computed by the paper's interior formula.
    pub const OK: Self = Self(0);
    /// On a boundary loop: the 1-ring is open, so eq. (8) measures the boundary's geodesic
    /// curvature, not the mean curvature, and eq. (9) does not apply. Curvatures are undefined;
    /// the normal comes from the faces and the angle defect holds `pi - sum(theta)`.
    pub const BOUNDARY: Self = Self(1 << 0);
    /// On a non-manifold edge (more than two faces) or a pinch (several face fans): no single
    /// tangent plane, so curvatures are undefined.
    pub const NON_MANIFOLD: Self = Self(1 << 1);
    /// Used by no face: every quantity is undefined and its area is 0.
    pub const ISOLATED: Self = Self(1 << 2);
    /// Touches a degenerate face (zero or near-zero area by a scale-invariant test) whose
    /// cotangents are unbounded: the Laplacian quantities (mean curvature normal, H, k1, k2,
    /// principal directions) are undefined. Angle defect, Gaussian curvature and area stay.
    pub const DEGENERATE: Self = Self(1 << 3);
    /// Two faces at an incident edge traverse it in the same direction: the faces' winding does
    /// not define one orientation here, so the normal's side (and the sign of H) is arbitrary.
    pub const INCONSISTENT_ORIENTATION: Self = Self(1 << 4);
    /// `H^2 - K < 0` (section 5.1): the discriminant was clamped to 0, so `k1 = k2 = H`.
    pub const CLAMPED: Self = Self(1 << 5);
    /// The incident faces' normals cancel (a fold, or a pinch of opposite sheets): there is no
    /// tangent plane, so the normal and every curvature but `K_G` are undefined.
    pub const FOLDED: Self = Self(1 << 7);
    /// The fitted curvature tensor is (nearly) isotropic: principal directions are an arbitrary
    /// (deterministic) orthonormal tangent frame.
    pub const UMBILIC: Self = Self(1 << 6);
    /// A neighbourhood estimator (`?estimator=jet`, ...) found too few points for its fit,
    /// even grown through the whole component: the values are the paper's one-ring ones.
    /// Never set by the paper's pass, and listed in a summary's counts only when some vertex
    /// has it (so that a default result is what it always was).
    pub const SPARSE_NEIGHBOURHOOD: Self = Self(1 << 8);

    /// Every flag with its wire name, most serious first: the first one present is the
    /// vertex's primary status.
    pub const NAMES: [(Self, &'static str); 9] = [
        (Self::ISOLATED, "isolated"),
        (Self::NON_MANIFOLD, "non_manifold"),
        (Self::DEGENERATE, "degenerate"),
        (Self::FOLDED, "folded"),
        (Self::BOUNDARY, "boundary"),
        (Self::SPARSE_NEIGHBOURHOOD, "sparse_neighbourhood"),
        (Self::INCONSISTENT_ORIENTATION, "inconsistent_orientation"),
        (Self::CLAMPED, "clamped"),
        (Self::UMBILIC, "umbilic"),
    ];

    pub const fn bits(self) -> u16 {
        self.0
    }

    pub const fn from_bits(bits: u16) -> Self {
        Self(bits)
    }

    pub const fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    pub const fn intersects(self, other: Self) -> bool {
        self.0 & other.0 != 0
    }

    pub fn insert(&mut self, other: Self) {
        self.0 |= other.0;
    }

    pub const fn intersection(self, other: Self) -> Self {
        Self(self.0 & other.0)
    }

    /// Flags listed in a summary's `status_counts` and `flag_counts` only where some vertex
    /// has them.
    pub const LISTED_WHEN_PRESENT: Self = Self::SPARSE_NEIGHBOURHOOD;

    pub const fn union(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }

    pub const fn is_ok(self) -> bool {
        self.0 == 0
    }

    /// The name of the most serious flag, or `"ok"`.
    pub fn primary_name(self) -> &'static str {
        Self::NAMES
            .iter()
            .find(|(flag, _)| self.contains(*flag))
            .map_or("ok", |(_, name)| name)
    }

    /// All flag names present, most serious first.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES
            .iter()
            .filter(move |(flag, _)| self.contains(*flag))
            .map(|(_, name)| *name)
    }

    /// Flags that make the curvature quantities from the cotangent Laplacian undefined.
    pub const LAPLACIAN_UNDEFINED: Self = Self(
        Self::BOUNDARY.0
            | Self::NON_MANIFOLD.0
            | Self::ISOLATED.0
            | Self::DEGENERATE.0
            | Self::FOLDED.0,
    );
}

impl std::fmt::Debug for VertexStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_ok() {
            return f.write_str("ok");
        }
        let names: Vec<_> = self.names().collect();
        f.write_str(&names.join("|"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primary_name_is_the_most_serious_flag() {
        let mut s = VertexStatus::OK;
        assert_eq!(s.primary_name(), "ok");
        s.insert(VertexStatus::UMBILIC);
        s.insert(VertexStatus::BOUNDARY);
        assert_eq!(s.primary_name(), "boundary");
        assert_eq!(s.names().collect::<Vec<_>>(), ["boundary", "umbilic"]);
        assert_eq!(format!("{s:?}"), "boundary|umbilic");
    }
}
