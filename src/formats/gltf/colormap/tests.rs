//! The colormaps, the default plot range and the map chosen by quantity.

use super::*;

#[test]
fn colormap_names_round_trip() {
    for &n in Colormap::NAMES {
        assert_eq!(n.parse::<Colormap>().unwrap().name(), n);
    }
    assert_eq!(
        "jet".parse::<Colormap>().unwrap_err(),
        "expected viridis, cividis, cool_warm or rainbow, got 'jet'"
    );
}

#[test]
fn signed_quantities_get_the_diverging_map() {
    let scalar = Quantity::ALL
        .into_iter()
        .filter(|q| q.components() == 1 && *q != Quantity::VertexStatus);
    for q in scalar {
        let expected = match q {
            Quantity::MixedArea | Quantity::VertexFlags => Colormap::Viridis,
            _ => Colormap::CoolWarm, // H, K, k1, k2, angle defect, integrated H
        };
        assert_eq!(Colormap::for_quantity(q), expected, "{}", q.name());
    }
}

#[test]
fn the_maps_ends_and_middles() {
    assert_eq!(Colormap::Cividis.srgb(0.0), CIVIDIS[0]);
    assert_eq!(Colormap::Cividis.srgb(1.0), CIVIDIS[255]);
    // Cool to warm: blue, a light grey middle, red.
    let [r, _, b] = Colormap::CoolWarm.srgb(0.0);
    assert!(b > 0.7 && r < 0.3);
    let [r, _, b] = Colormap::CoolWarm.srgb(1.0);
    assert!(r > 0.7 && b < 0.2);
    assert!(Colormap::CoolWarm.srgb(0.5).iter().all(|&c| c > 0.8));
    // MeshLab's ramp in four equal steps.
    let rainbow = [0.0, 0.25, 0.5, 0.75, 1.0].map(|t| Colormap::Rainbow.srgb(t));
    assert_eq!(rainbow, RAINBOW_STOPS);
    assert_eq!(Colormap::Rainbow.srgb(0.125), [1.0, 0.5, 0.0]);
    for map in [
        Colormap::Viridis,
        Colormap::Cividis,
        Colormap::CoolWarm,
        Colormap::Rainbow,
    ] {
        assert_eq!(map.srgb(-1.0), map.srgb(0.0), "{map}: clamped");
        assert_eq!(
            map.srgb(f64::NAN),
            map.srgb(0.5),
            "{map}: NaN is the middle"
        );
        assert_eq!(map.linear(0.3), map.srgb(0.3).map(srgb_to_linear), "{map}");
    }
}

#[test]
fn plot_range_clips_at_the_percentiles() {
    // 0..=100: the 2nd and 98th percentile are 2 and 98.
    let v: Vec<f64> = (0..=100).map(f64::from).collect();
    assert_eq!(plot_range(v.iter().copied(), false), Some((2.0, 98.0)));
    // Signed: symmetric about 0 by the larger magnitude, whichever side it is on.
    assert_eq!(plot_range(v.iter().copied(), true), Some((-98.0, 98.0)));
    assert_eq!(plot_range(v.iter().map(|x| -x), true), Some((-98.0, 98.0)));
    let skewed: Vec<f64> = (0..=100).map(|i| f64::from(i) - 10.0).collect();
    assert_eq!(plot_range(skewed, true), Some((-88.0, 88.0)));
}

#[test]
fn plot_range_ignores_undefined_values() {
    let v: Vec<f64> = (0..=100).map(f64::from).collect();
    let mut with_undefined = v.clone();
    with_undefined.extend([f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::NAN]);
    for signed in [false, true] {
        assert_eq!(
            plot_range(with_undefined.iter().copied(), signed),
            plot_range(v.iter().copied(), signed)
        );
        assert_eq!(
            plot_range([f64::NAN, f64::INFINITY], signed),
            None,
            "none defined"
        );
        assert_eq!(plot_range([], signed), None);
    }
    assert_eq!(color_range(&with_undefined), Some((2.0, 98.0)));
}

#[test]
fn all_equal_values_give_the_middle_colour() {
    assert_eq!(plot_range([5.0; 7], false), Some((5.0, 5.0)));
    assert_eq!(plot_range([5.0; 7], true), Some((-5.0, 5.0)));
    assert_eq!(plot_range([0.0; 7], true), Some((0.0, 0.0)));
    let flat = ColorBy {
        values: vec![0.0; 3],
        range: Some((0.0, 0.0)),
    };
    let [r, g, b] = Colormap::CoolWarm.linear(0.5);
    assert_eq!(
        vertex_colors(&flat, Colormap::CoolWarm),
        vec![[r, g, b, 1.0]; 3]
    );
}

#[test]
fn a_reversed_range_reverses_the_map() {
    let values = vec![-1.0, 0.0, 1.0, f64::NAN];
    let colors = |range| {
        let c = ColorBy {
            values: values.clone(),
            range: Some(range),
        };
        vertex_colors(&c, Colormap::CoolWarm)
    };
    let forward = colors((-1.0, 1.0));
    let reversed = colors((1.0, -1.0));
    assert_eq!(forward[0], reversed[2]);
    assert_eq!(forward[2], reversed[0]);
    assert_eq!(forward[1], reversed[1]);
    let [r, g, b] = Colormap::CoolWarm.linear(0.0);
    assert_eq!(forward[0], [r, g, b, 1.0], "lo gets the first colour");
    assert_eq!(reversed[3][..3], UNDEFINED_GREY, "undefined stays grey");
}
