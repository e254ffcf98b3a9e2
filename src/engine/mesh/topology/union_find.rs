//! A serial union-find: the fans of one vertex's faces, the boundary loops, and the tests'
//! oracle for the parallel component count.

pub(super) fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let grand = parent[parent[x as usize] as usize];
        parent[x as usize] = grand;
        x = grand;
    }
    x
}

pub(super) fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

/// Number of connected components of the graph with the given edges, among the vertices that
/// touch at least one edge.
pub(super) fn count_components(
    vertex_count: usize,
    edges: impl Iterator<Item = [u32; 2]>,
) -> usize {
    let mut parent: Vec<u32> = (0..vertex_count as u32).collect();
    let mut touched = vec![false; vertex_count];
    for [a, b] in edges {
        touched[a as usize] = true;
        touched[b as usize] = true;
        union(&mut parent, a, b);
    }
    (0..vertex_count)
        .filter(|&v| touched[v] && find(&mut parent, v as u32) == v as u32)
        .count()
}
