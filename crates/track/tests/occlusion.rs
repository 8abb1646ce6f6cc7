//! The occlusion rule of the photometric losses: pixels outside the mask
//! but inside its convex hull (an occluder across the object) are left out
//! of the whole-crop loss; background outside the hull is kept.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report

use gsgtrack_structure::Pinhole;
use gsgtrack_track::occlusion::{hull_gaps, photometric_weights};
use gsgtrack_track::{Frame, View};

fn mask_of(w: usize, h: usize, f: impl Fn(usize, usize) -> bool) -> Vec<bool> {
    (0..w * h).map(|i| f(i % w, i / w)).collect()
}

#[test]
fn a_bar_across_the_object_is_a_gap_the_background_is_not() {
    let (w, h) = (40, 30);
    // A 20 x 20 square with a 4-pixel bar (the "finger") removed across it.
    let inside = |x: usize, y: usize| (10..30).contains(&x) && (5..25).contains(&y);
    let bar = |_x: usize, y: usize| (13..17).contains(&y);
    let mask = mask_of(w, h, |x, y| inside(x, y) && !bar(x, y));
    let gaps = hull_gaps(&mask, w, h);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            assert_eq!(gaps[i], inside(x, y) && bar(x, y), "pixel ({x}, {y})");
        }
    }
    // Convex masks have no gaps; an empty one neither.
    assert!(!hull_gaps(&mask_of(w, h, inside), w, h).iter().any(|&g| g));
    assert!(!hull_gaps(&vec![false; w * h], w, h).iter().any(|&g| g));
}

#[test]
fn an_l_shape_gaps_its_concave_corner_and_weights_follow() {
    let (w, h) = (20, 20);
    // An L: the left column block and the bottom row block.
    let mask = mask_of(w, h, |x, y| {
        (2..6).contains(&x) && (2..18).contains(&y) || (2..18).contains(&x) && (14..18).contains(&y)
    });
    let gaps = hull_gaps(&mask, w, h);
    // Just inside the hypotenuse, in the concave corner: a gap.
    assert!(gaps[12 * w + 8]);
    // Beyond the hypotenuse (top right) and outside the L's box: background.
    assert!(!gaps[4 * w + 15] && !gaps[19 * w + 19] && !gaps[0]);
    let rgb = vec![0.5; 3 * w * h];
    let f = Frame {
        index: 0,
        width: w,
        height: h,
        rgb,
        mask,
        occluder: None,
        intrinsics: Pinhole::new(20.0, 20.0, 10.0, 10.0),
        depth: None,
    };
    let v = View::of(&f, [20, 20], 0.0).unwrap();
    let g = hull_gaps(&v.mask, v.width(), v.height());
    assert_eq!(photometric_weights(&v, false, None), None);
    // Inside the mask only, whatever the gaps.
    let inm = photometric_weights(&v, true, Some(&g)).unwrap();
    assert_eq!(
        inm.iter().filter(|&&x| x == 1.0).count(),
        v.mask.iter().filter(|&&m| m).count()
    );
    let occ = photometric_weights(&v, false, Some(&g)).unwrap();
    assert!(occ.iter().zip(&g).all(|(w, g)| (*w == 0.0) == *g));
    assert!(g.iter().any(|&x| x));
}
