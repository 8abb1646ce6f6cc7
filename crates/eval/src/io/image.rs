//! PNG images: 8-bit RGB/grey and 16-bit grey (depth in millimetres).

use std::fs::File;
use std::path::Path;

use crate::EvalError;

/// A decoded PNG, samples widened to 16 bits.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channels per pixel (1 grey, 2 grey+alpha, 3 RGB, 4 RGBA).
    pub channels: usize,
    /// Bits per sample in the file (8 or 16).
    pub bit_depth: u8,
    /// Samples, row-major, channels interleaved.
    pub data: Vec<u16>,
}

impl Image {
    /// RGB in `[0, 1]` (grey replicated, alpha dropped).
    pub fn to_rgb_f32(&self) -> Vec<f32> {
        let max = if self.bit_depth == 16 { 65535.0 } else { 255.0 };
        let mut out = Vec::with_capacity(self.width * self.height * 3);
        for px in self.data.chunks_exact(self.channels) {
            let (r, g, b) = match self.channels {
                1 | 2 => (px[0], px[0], px[0]),
                _ => (px[0], px[1], px[2]),
            };
            out.extend([f32::from(r) / max, f32::from(g) / max, f32::from(b) / max]);
        }
        out
    }

    /// The first channel of every pixel.
    pub fn first_channel(&self) -> Vec<u16> {
        self.data
            .chunks_exact(self.channels)
            .map(|p| p[0])
            .collect()
    }
}

/// A PNG's size, channels and bit depth from its header alone (after the
/// same expansion as [`read_png`]), without decoding the pixels.
pub fn png_header(path: &Path) -> Result<(usize, usize, usize, u8), EvalError> {
    let file = File::open(path).map_err(|e| EvalError::io(path, e))?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND);
    let reader = decoder
        .read_info()
        .map_err(|e| EvalError::io(path, format!("not a readable PNG: {e}")))?;
    let (color, depth) = reader.output_color_type();
    let info = reader.info();
    Ok((
        info.width as usize,
        info.height as usize,
        color.samples(),
        if depth == png::BitDepth::Sixteen {
            16
        } else {
            8
        },
    ))
}

/// Reads a PNG (8- or 16-bit; palette and low bit depths are expanded).
pub fn read_png(path: &Path) -> Result<Image, EvalError> {
    let bytes = std::fs::read(path).map_err(|e| EvalError::io(path, e))?;
    decode_png(&bytes, path)
}

/// The most decoded bytes a PNG may claim (1 GiB: a 16-bit RGBA image of
/// 11k x 11k); a header beyond it is refused before any allocation.
pub const PNG_MAX_BYTES: usize = 1 << 30;

/// [`read_png`] on the file's bytes (`path` names it in errors).
pub fn decode_png(bytes: &[u8], path: &Path) -> Result<Image, EvalError> {
    let mut decoder = png::Decoder::new_with_limits(
        std::io::Cursor::new(bytes),
        png::Limits {
            bytes: PNG_MAX_BYTES,
        },
    );
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder
        .read_info()
        .map_err(|e| EvalError::io(path, format!("not a readable PNG: {e}")))?;
    let size = reader
        .output_buffer_size()
        .filter(|&n| n <= PNG_MAX_BYTES)
        .ok_or_else(|| EvalError::io(path, "PNG too large (over 1 GiB decoded)"))?;
    let mut buf = vec![0u8; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| EvalError::io(path, format!("corrupt PNG: {e}")))?;
    let channels = info.color_type.samples();
    let (width, height) = (info.width as usize, info.height as usize);
    let bytes = &buf[..info.buffer_size()];
    let data: Vec<u16> = match info.bit_depth {
        png::BitDepth::Sixteen => bytes
            .chunks_exact(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect(),
        _ => bytes.iter().map(|&b| u16::from(b)).collect(),
    };
    let bit_depth = if info.bit_depth == png::BitDepth::Sixteen {
        16
    } else {
        8
    };
    if data.len() != width * height * channels {
        return Err(EvalError::io(path, "PNG has an unexpected buffer layout"));
    }
    Ok(Image {
        width,
        height,
        channels,
        bit_depth,
        data,
    })
}

fn write(
    path: &Path,
    width: usize,
    height: usize,
    color: png::ColorType,
    depth: png::BitDepth,
    bytes: &[u8],
) -> Result<(), EvalError> {
    gsgtrack_geom::io::write_atomic_with(path, |file| {
        let mut enc = png::Encoder::new(file, width as u32, height as u32);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut w = enc.write_header().map_err(std::io::Error::other)?;
        w.write_image_data(bytes).map_err(std::io::Error::other)?;
        w.finish().map_err(std::io::Error::other)
    })
    .map_err(|e| EvalError::io(path, e))
}

/// Writes RGB in `[0, 1]` as an 8-bit PNG (rounded, clamped), atomically.
pub fn write_rgb8(path: &Path, width: usize, height: usize, rgb: &[f32]) -> Result<(), EvalError> {
    let bytes: Vec<u8> = rgb
        .iter()
        .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    write(
        path,
        width,
        height,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        &bytes,
    )
}

/// Writes interleaved 8-bit RGB bytes as a PNG, atomically.
pub fn write_rgb8_bytes(
    path: &Path,
    width: usize,
    height: usize,
    rgb: &[u8],
) -> Result<(), EvalError> {
    if rgb.len() != width * height * 3 {
        return Err(EvalError::Invalid(format!(
            "{}: {} bytes for a {width}x{height} RGB image",
            path.display(),
            rgb.len()
        )));
    }
    write(
        path,
        width,
        height,
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        rgb,
    )
}

/// Writes an 8-bit grey PNG, atomically.
pub fn write_gray8(path: &Path, width: usize, height: usize, v: &[u8]) -> Result<(), EvalError> {
    write(
        path,
        width,
        height,
        png::ColorType::Grayscale,
        png::BitDepth::Eight,
        v,
    )
}

/// Writes a 16-bit grey PNG (depth in millimetres), atomically.
pub fn write_gray16(path: &Path, width: usize, height: usize, v: &[u16]) -> Result<(), EvalError> {
    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_be_bytes()).collect();
    write(
        path,
        width,
        height,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        &bytes,
    )
}
