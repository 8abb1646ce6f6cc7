//! Images: PNG (8-bit RGB/grey, 16-bit grey for depth in millimetres) read
//! and written, baseline and progressive JPEG read (colour frames of
//! real datasets: HO3D, phone videos); the format is told by the file's
//! first bytes, not its name.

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

/// The image formats a frame may come in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// PNG (lossless; masks and depth must be PNG).
    Png,
    /// JPEG (colour frames only).
    Jpeg,
}

/// The format of `bytes` by its signature; `None` for anything else.
pub fn sniff(bytes: &[u8]) -> Option<ImageFormat> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        Some(ImageFormat::Png)
    } else if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        Some(ImageFormat::Jpeg)
    } else {
        None
    }
}

/// Whether `path` is named like an image this module reads (`.png`,
/// `.jpg`, `.jpeg`, any case).
pub fn is_image_name(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
}

/// Reads a PNG or a JPEG (told by its first bytes). JPEGs decode to 8-bit
/// RGB (grey and CMYK converted).
pub fn read_image(path: &Path) -> Result<Image, EvalError> {
    let bytes = std::fs::read(path).map_err(|e| EvalError::io(path, e))?;
    decode_image(&bytes, path)
}

/// [`read_image`] on the file's bytes (`path` names it in errors).
pub fn decode_image(bytes: &[u8], path: &Path) -> Result<Image, EvalError> {
    match sniff(bytes) {
        Some(ImageFormat::Png) => decode_png(bytes, path),
        Some(ImageFormat::Jpeg) => decode_jpeg(bytes, path),
        None => Err(EvalError::io(path, "not a PNG or JPEG image")),
    }
}

/// An image's size, channels and bit depth from its header alone (PNG or
/// JPEG; JPEGs report 3 channels of 8 bits, as [`read_image`] returns
/// them).
pub fn image_header(path: &Path) -> Result<(usize, usize, usize, u8), EvalError> {
    let mut head = [0u8; 8];
    {
        use std::io::Read;
        let mut f = File::open(path).map_err(|e| EvalError::io(path, e))?;
        let n = f.read(&mut head).map_err(|e| EvalError::io(path, e))?;
        if sniff(&head[..n]) == Some(ImageFormat::Png) {
            return png_header(path);
        }
    }
    let bytes = std::fs::read(path).map_err(|e| EvalError::io(path, e))?;
    if sniff(&bytes) != Some(ImageFormat::Jpeg) {
        return Err(EvalError::io(path, "not a PNG or JPEG image"));
    }
    let mut dec = jpeg_decoder(&bytes);
    dec.decode_headers()
        .map_err(|e| EvalError::io(path, format!("not a readable JPEG: {e:?}")))?;
    let info = dec
        .info()
        .ok_or_else(|| EvalError::io(path, "JPEG without a frame header"))?;
    Ok((usize::from(info.width), usize::from(info.height), 3, 8))
}

fn jpeg_decoder(bytes: &[u8]) -> zune_jpeg::JpegDecoder<zune_core::bytestream::ZCursor<&[u8]>> {
    let options = zune_core::options::DecoderOptions::default()
        .jpeg_set_out_colorspace(zune_core::colorspace::ColorSpace::RGB)
        .set_max_width(JPEG_MAX_SIDE)
        .set_max_height(JPEG_MAX_SIDE);
    zune_jpeg::JpegDecoder::new_with_options(zune_core::bytestream::ZCursor::new(bytes), options)
}

/// The largest JPEG side accepted (16384 pixels); a header beyond it is
/// refused before any allocation.
pub const JPEG_MAX_SIDE: usize = 16384;

/// Decodes a JPEG (baseline or progressive) to 8-bit RGB.
pub fn decode_jpeg(bytes: &[u8], path: &Path) -> Result<Image, EvalError> {
    let mut dec = jpeg_decoder(bytes);
    let rgb = dec
        .decode()
        .map_err(|e| EvalError::io(path, format!("corrupt JPEG: {e:?}")))?;
    let info = dec
        .info()
        .ok_or_else(|| EvalError::io(path, "JPEG without a frame header"))?;
    let (width, height) = (usize::from(info.width), usize::from(info.height));
    if rgb.len() != width * height * 3 {
        return Err(EvalError::io(
            path,
            "JPEG decoded to an unexpected buffer size",
        ));
    }
    Ok(Image {
        width,
        height,
        channels: 3,
        bit_depth: 8,
        data: rgb.into_iter().map(u16::from).collect(),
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
