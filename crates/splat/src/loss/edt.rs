//! Exact Euclidean distance transform (Felzenszwalb and Huttenlocher,
//! "Distance Transforms of Sampled Functions", 2012): the squared 1D
//! transform by the lower envelope of parabolas, applied to every column
//! and then every row. Distances are between pixel centres, as
//! `scipy.ndimage.distance_transform_edt`. Also the square dilation of a
//! mask ([`dilate`]), which the tracker's occlusion rule and the
//! evaluation share.

/// Squared 1D distance transform of `f` in place (`f[q] = 0` at sites,
/// `INF` elsewhere); `v`, `z`, `d` are scratch of length `n`, `n + 1`, `n`.
fn dt1d(f: &mut [f32], v: &mut [usize], z: &mut [f32], d: &mut [f32]) {
    let n = f.len();
    // Lower envelope of the parabolas rooted at the finite samples.
    let mut k: isize = -1;
    for q in 0..n {
        if f[q] == f32::INFINITY {
            continue;
        }
        let qf = q as f32;
        loop {
            if k < 0 {
                k = 0;
                v[0] = q;
                z[0] = f32::NEG_INFINITY;
                z[1] = f32::INFINITY;
                break;
            }
            let p = v[k as usize];
            let pf = p as f32;
            let s = ((f[q] + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf));
            if s <= z[k as usize] {
                k -= 1;
                continue;
            }
            k += 1;
            v[k as usize] = q;
            z[k as usize] = s;
            z[k as usize + 1] = f32::INFINITY;
            break;
        }
    }
    if k < 0 {
        return; // no site: everything stays infinite
    }
    let mut k = 0usize;
    for q in 0..n {
        while z[k + 1] < q as f32 {
            k += 1;
        }
        let p = v[k];
        let dq = q as f32 - p as f32;
        d[q] = dq * dq + f[p];
    }
    f.copy_from_slice(&d[..n]);
}

/// For every pixel, the distance to the nearest pixel where `site` is
/// true (0 at sites), row-major `width x height`. Without any site every
/// distance is infinite.
pub fn distance_to(site: &[bool], width: usize, height: usize) -> Vec<f32> {
    assert_eq!(
        site.len(),
        width * height,
        "mask size does not match the image"
    );
    let mut g: Vec<f32> = site
        .iter()
        .map(|&s| if s { 0.0 } else { f32::INFINITY })
        .collect();
    let n = width.max(height);
    let (mut v, mut z, mut d) = (vec![0usize; n], vec![0.0f32; n + 1], vec![0.0f32; n]);
    let mut col = vec![0.0f32; height];
    for x in 0..width {
        for y in 0..height {
            col[y] = g[y * width + x];
        }
        dt1d(&mut col, &mut v, &mut z, &mut d[..height]);
        for y in 0..height {
            g[y * width + x] = col[y];
        }
    }
    for row in g.chunks_exact_mut(width) {
        dt1d(row, &mut v, &mut z, &mut d[..width]);
    }
    g.iter_mut().for_each(|x| *x = x.sqrt());
    g
}

/// `(inside, outside)` transforms of a mask: `inside[p]` is the distance
/// from a mask pixel to the nearest non-mask pixel (0 outside the mask),
/// `outside[p]` the distance from a non-mask pixel to the mask (0 inside),
/// exactly `scipy.ndimage.distance_transform_edt(mask)` and `(~mask)`.
pub fn inside_outside(mask: &[bool], width: usize, height: usize) -> (Vec<f32>, Vec<f32>) {
    let outside_sites: Vec<bool> = mask.iter().map(|m| !m).collect();
    (
        distance_to(&outside_sites, width, height),
        distance_to(mask, width, height),
    )
}

/// `mask` dilated by a `(2r + 1)`-pixel square (separable max filter).
pub fn dilate(mask: &[bool], width: usize, height: usize, r: usize) -> Vec<bool> {
    if r == 0 {
        return mask.to_vec();
    }
    let mut rows = vec![false; mask.len()];
    for y in 0..height {
        for x in 0..width {
            let (lo, hi) = (x.saturating_sub(r), (x + r).min(width - 1));
            rows[y * width + x] = (lo..=hi).any(|xx| mask[y * width + xx]);
        }
    }
    let mut out = vec![false; mask.len()];
    for y in 0..height {
        let (lo, hi) = (y.saturating_sub(r), (y + r).min(height - 1));
        for x in 0..width {
            out[y * width + x] = (lo..=hi).any(|yy| rows[yy * width + x]);
        }
    }
    out
}
