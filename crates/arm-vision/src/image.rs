//! Plain image types (bytes + size + stride) and their bridge to OpenCV, plus image files
//! (JPEG read with `zune-jpeg`, PNG read and written with the `image` crate, with a pixel
//! budget).
//!
//! The public API of the crate takes [`ImageView`] (borrowed bytes) or returns [`Image`]
//! (owned bytes), so callers (the app, the Python bindings) never see an OpenCV type.

use std::ffi::c_void;
use std::path::Path;

use opencv::core::{self as cvcore, Mat};
use opencv::prelude::*;

use crate::error::{Error, Result};

/// Channel order of an 8-bit image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PixelFormat {
    /// Blue, green, red (OpenCV's order), 3 bytes a pixel.
    #[default]
    Bgr,
    /// Red, green, blue (numpy / PIL order), 3 bytes a pixel.
    Rgb,
    /// One grey byte a pixel.
    Gray,
}

impl PixelFormat {
    /// Bytes per pixel.
    #[must_use]
    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Bgr | PixelFormat::Rgb => 3,
            PixelFormat::Gray => 1,
        }
    }
}

/// A borrowed 8-bit image: `height` rows of `stride` bytes, each row starting with `width`
/// pixels of [`PixelFormat::channels`] bytes.
#[derive(Debug, Clone, Copy)]
pub struct ImageView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
    format: PixelFormat,
}

impl<'a> ImageView<'a> {
    /// Wraps bytes as an image, checking that they hold `height` rows of `stride` bytes
    /// (the last row may stop after its pixels) and that `stride >= width * channels`.
    ///
    /// # Errors
    /// [`Error::EmptyImage`] for a zero width or height, [`Error::BadImageSize`] when the
    /// numbers do not agree with `data.len()`.
    pub fn new(
        data: &'a [u8],
        width: usize,
        height: usize,
        stride: usize,
        format: PixelFormat,
    ) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(Error::EmptyImage { width, height });
        }
        let channels = format.channels();
        let row = width.checked_mul(channels);
        let needed = row.and_then(|r| stride.checked_mul(height - 1)?.checked_add(r));
        let fits_i32 = i32::try_from(width).is_ok()
            && i32::try_from(height).is_ok()
            && i32::try_from(stride).is_ok();
        match (row, needed) {
            (Some(r), Some(n)) if stride >= r && data.len() >= n && fits_i32 => Ok(ImageView {
                data,
                width,
                height,
                stride,
                format,
            }),
            _ => Err(Error::BadImageSize {
                width,
                height,
                stride,
                channels,
                len: data.len(),
            }),
        }
    }

    /// Width, px.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }
    /// Height, px.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }
    /// Bytes per row.
    #[must_use]
    pub fn stride(&self) -> usize {
        self.stride
    }
    /// Channel order.
    #[must_use]
    pub fn format(&self) -> PixelFormat {
        self.format
    }
    /// The bytes.
    #[must_use]
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// Runs `f` on an OpenCV header over these bytes (no copy). The `Mat` must only be
    /// read: it aliases a shared slice.
    pub(crate) fn with_mat<R>(&self, f: impl FnOnce(&Mat) -> Result<R>) -> Result<R> {
        let typ = match self.format {
            PixelFormat::Bgr | PixelFormat::Rgb => cvcore::CV_8UC3,
            PixelFormat::Gray => cvcore::CV_8UC1,
        };
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_possible_wrap,
            reason = "sizes were checked to fit i32 in ImageView::new"
        )]
        let (rows, cols) = (self.height as i32, self.width as i32);
        // SAFETY: `new` checked that `data` holds `height` rows of `stride` bytes with
        // `width * channels <= stride`; the header lives only inside this call while the
        // borrow of `data` is alive, and `f` only reads through a shared `&Mat`.
        let mat = unsafe {
            Mat::new_rows_cols_with_data_unsafe(
                rows,
                cols,
                typ,
                self.data.as_ptr().cast_mut().cast::<c_void>(),
                self.stride,
            )?
        };
        f(&mat)
    }

    /// A grey copy as an OpenCV matrix.
    pub(crate) fn to_gray_mat(self) -> Result<Mat> {
        self.with_mat(|m| {
            let mut out = Mat::default();
            match self.format {
                PixelFormat::Gray => m.copy_to(&mut out)?,
                PixelFormat::Bgr => {
                    opencv::imgproc::cvt_color(m, &mut out, opencv::imgproc::COLOR_BGR2GRAY, 0)?;
                }
                PixelFormat::Rgb => {
                    opencv::imgproc::cvt_color(m, &mut out, opencv::imgproc::COLOR_RGB2GRAY, 0)?;
                }
            }
            Ok(out)
        })
    }
}

/// `image` resampled by `factor` (pixel areas averaged when shrinking, bilinear when
/// enlarging), in its own channel order: the same scene at another resolution.
///
/// # Errors
/// [`Error::InvalidParameter`] for a factor that is not finite and positive or that
/// leaves no pixel (or more than 2^28).
pub fn resized(image: &ImageView<'_>, factor: f64) -> Result<Image> {
    #[allow(clippy::cast_precision_loss, reason = "image sizes")]
    let (w, h) = (
        (image.width() as f64 * factor).round(),
        (image.height() as f64 * factor).round(),
    );
    if !factor.is_finite() || factor <= 0.0 || w < 1.0 || h < 1.0 || w * h > f64::from(1u32 << 28) {
        return Err(Error::InvalidParameter {
            what: "resize factor",
            value: format!("{factor}"),
            hint: "a positive factor that leaves 1..2^28 pixels, e.g. 0.5 or 2",
        });
    }
    let format = image.format();
    image.with_mat(|m| {
        let mut out = Mat::default();
        let interp = if factor < 1.0 {
            opencv::imgproc::INTER_AREA
        } else {
            opencv::imgproc::INTER_LINEAR
        };
        #[allow(clippy::cast_possible_truncation, reason = "checked above")]
        opencv::imgproc::resize(
            m,
            &mut out,
            cvcore::Size::new(w as i32, h as i32),
            0.0,
            0.0,
            interp,
        )?;
        let mut img = Image::from_mat(&out)?;
        img.format = format;
        Ok(img)
    })
}

/// An owned, tightly packed 8-bit image (stride = width * channels).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Pixel bytes, row after row.
    pub data: Vec<u8>,
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Channel order.
    pub format: PixelFormat,
}

impl Image {
    /// A view of this image.
    ///
    /// # Errors
    /// [`Error::BadImageSize`] when the fields were edited into disagreement.
    pub fn view(&self) -> Result<ImageView<'_>> {
        ImageView::new(
            &self.data,
            self.width,
            self.height,
            self.width * self.format.channels(),
            self.format,
        )
    }

    /// Copies an 8-bit OpenCV matrix with 1 or 3 channels (3 is taken as BGR).
    ///
    /// # Errors
    /// [`Error::EmptyImage`], [`Error::BadChannels`] for other types.
    pub fn from_mat(m: &Mat) -> Result<Image> {
        if m.empty() || m.rows() <= 0 || m.cols() <= 0 {
            return Err(Error::EmptyImage {
                width: usize::try_from(m.cols()).unwrap_or(0),
                height: usize::try_from(m.rows()).unwrap_or(0),
            });
        }
        let format = match m.typ() {
            t if t == cvcore::CV_8UC3 => PixelFormat::Bgr,
            t if t == cvcore::CV_8UC1 => PixelFormat::Gray,
            t => {
                return Err(Error::BadChannels {
                    expected: 3,
                    got: m.channels(),
                    cv_type: t,
                });
            }
        };
        let data = if m.is_continuous() {
            m.data_bytes()?.to_vec()
        } else {
            m.try_clone()?.data_bytes()?.to_vec()
        };
        Ok(Image {
            data,
            width: usize::try_from(m.cols()).unwrap_or(0),
            height: usize::try_from(m.rows()).unwrap_or(0),
            format,
        })
    }
}

/// The largest image [`load_image`] decodes, in pixels: 50 megapixels (a 8660x5770 photo,
/// 150 MB as BGR). Larger files are refused from their header, before any pixel memory is
/// allocated (a small PNG can declare 20000x20000 px, 1.2 GB of pixels).
pub const MAX_IMAGE_PIXELS: u64 = 50_000_000;

/// Reads an image file (PNG or JPEG) as BGR, refusing images over [`MAX_IMAGE_PIXELS`].
///
/// # Errors
/// [`Error::ImageRead`] when the file is missing, a folder, not an image, or too large.
pub fn load_image(path: impl AsRef<Path>) -> Result<Image> {
    let path = path.as_ref();
    let fail = |reason: String| Error::ImageRead {
        path: path.to_path_buf(),
        reason,
    };
    if path.is_dir() {
        return Err(fail(
            "a folder, not an image file; give the path of a PNG or JPEG".into(),
        ));
    }
    if !path.is_file() {
        return Err(fail("no such file".into()));
    }
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    decode_image(&bytes).map_err(fail)
}

/// Decodes a PNG or JPEG file's bytes as BGR, refusing images over [`MAX_IMAGE_PIXELS`]
/// from their header, before any pixel memory is allocated. JPEGs are decoded by
/// `zune-jpeg` (also the camera's MJPEG frames), PNGs by the `image` crate.
///
/// # Errors
/// Why the bytes are not an image this decodes, or too large one, in words.
pub fn decode_image(bytes: &[u8]) -> core::result::Result<Image, String> {
    let not_image = |e: String| format!("not a PNG or JPEG image this can decode ({e})");
    let reader = || {
        ::image::io::Reader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| not_image(e.to_string()))
    };
    let (width, height) = reader()?
        .into_dimensions()
        .map_err(|e| not_image(e.to_string()))?;
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_IMAGE_PIXELS {
        return Err(format!(
            "it is {width}x{height} px ({:.0} megapixels), more than the {} megapixels \
             accepted: scale it down first",
            pixels as f64 / 1e6,
            MAX_IMAGE_PIXELS / 1_000_000
        ));
    }
    if bytes.starts_with(&[0xFF, 0xD8]) {
        return decode_jpeg(bytes, width as usize, height as usize).map_err(not_image);
    }
    let mut reader = reader()?;
    let mut limits = ::image::io::Limits::default();
    limits.max_image_width = Some(width);
    limits.max_image_height = Some(height);
    // Decoders may work in 16-bit RGBA (8 bytes a pixel) before the conversion to BGR.
    limits.max_alloc = Some(MAX_IMAGE_PIXELS * 8);
    reader.limits(limits);
    let mut rgb = reader
        .decode()
        .map_err(|e| not_image(e.to_string()))?
        .into_rgb8();
    for px in rgb.pixels_mut() {
        px.0.swap(0, 2);
    }
    Ok(Image {
        data: rgb.into_raw(),
        width: width as usize,
        height: height as usize,
        format: PixelFormat::Bgr,
    })
}

/// A JPEG as BGR, at most `max_width` x `max_height` (the decoder refuses a larger one).
///
/// # Errors
/// The decoder's complaint, in words.
pub fn decode_jpeg(
    bytes: &[u8],
    max_width: usize,
    max_height: usize,
) -> core::result::Result<Image, String> {
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::BGR)
        .set_max_width(max_width)
        .set_max_height(max_height);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(bytes, options);
    let data = decoder.decode().map_err(|e| format!("{e:?}"))?;
    let (width, height) = decoder
        .dimensions()
        .ok_or_else(|| "no frame header".to_owned())?;
    if data.len() != width * height * 3 {
        return Err(format!(
            "{} bytes of pixels for {width}x{height}",
            data.len()
        ));
    }
    Ok(Image {
        data,
        width,
        height,
        format: PixelFormat::Bgr,
    })
}

/// Writes an image file; the format follows the extension (`.png`, `.jpg` or `.jpeg`).
///
/// # Errors
/// [`Error::ImageWrite`] for another extension or an unwritable folder.
pub fn save_image(path: impl AsRef<Path>, image: &ImageView<'_>) -> Result<()> {
    let path = path.as_ref();
    let fail = |reason: String| Error::ImageWrite {
        path: path.to_path_buf(),
        reason,
    };
    let format = ::image::ImageFormat::from_path(path)
        .ok()
        .filter(|f| matches!(f, ::image::ImageFormat::Png | ::image::ImageFormat::Jpeg))
        .ok_or_else(|| fail("the name does not end in .png, .jpg or .jpeg".into()))?;
    let (w, h) = (image.width(), image.height());
    let channels = image.format().channels();
    let mut packed = Vec::with_capacity(w * h * channels);
    for row in image.data().chunks(image.stride()).take(h) {
        let row = &row[..w * channels];
        match image.format() {
            PixelFormat::Bgr => {
                packed.extend(row.chunks_exact(3).flat_map(|p| [p[2], p[1], p[0]]));
            }
            PixelFormat::Rgb | PixelFormat::Gray => packed.extend_from_slice(row),
        }
    }
    let colour = match image.format() {
        PixelFormat::Bgr | PixelFormat::Rgb => ::image::ColorType::Rgb8,
        PixelFormat::Gray => ::image::ColorType::L8,
    };
    #[allow(
        clippy::cast_possible_truncation,
        reason = "ImageView::new checked that the sizes fit i32"
    )]
    ::image::save_buffer_with_format(path, &packed, w as u32, h as u32, colour, format)
        .map_err(|e| fail(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::{ImageView, MAX_IMAGE_PIXELS, PixelFormat, load_image, save_image};
    use crate::error::Error;

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("arm-vision-img-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir.join(name)
    }

    #[test]
    fn files_keep_bgr_order_and_store_rgb() {
        // 3x2 px, stride 10 (1 byte of padding a row): a red, a green and a blue pixel a row.
        let mut px = Vec::new();
        for _ in 0..2 {
            px.extend([0, 0, 255, 0, 255, 0, 255, 0, 0, 7]);
        }
        let view = ImageView::new(&px, 3, 2, 10, PixelFormat::Bgr).expect("view");
        let path = scratch("rgb.png");
        save_image(&path, &view).expect("saved");
        let stored = ::image::open(&path).expect("a PNG").into_rgb8();
        assert_eq!(
            stored.get_pixel(0, 1).0,
            [255, 0, 0],
            "BGR red is stored as RGB red"
        );
        assert_eq!(stored.get_pixel(2, 0).0, [0, 0, 255]);
        let back = load_image(&path).expect("read back");
        assert_eq!(
            (back.width, back.height, back.format),
            (3, 2, PixelFormat::Bgr)
        );
        assert_eq!(back.data[..9], px[..9]);
        assert_eq!(back.data[9..], px[10..19]);
    }

    #[test]
    fn an_image_over_the_pixel_budget_is_refused_from_its_header() {
        // A PNG of 74 bytes that declares 20000x20000 px (1.2 GB as BGR): the header and
        // the first 1000 bytes of pixel rows (zlib of zeros, from Python's zlib.compress).
        const ZEROS_ZLIB: [u8; 17] = [
            0x78, 0xda, 0x63, 0x60, 0x18, 0x05, 0xa3, 0x60, 0x14, 0x0c, 0x77, 0x00, 0x00, 0x03,
            0xe8, 0x00, 0x01,
        ];
        let path = scratch("huge.png");
        let file = std::fs::File::create(&path).expect("create");
        let mut enc = png::Encoder::new(file, 20_000, 20_000);
        enc.set_color(png::ColorType::Rgb);
        let mut w = enc.write_header().expect("header");
        w.write_chunk(png::chunk::IDAT, &ZEROS_ZLIB).expect("IDAT");
        drop(w);
        assert!(std::fs::metadata(&path).expect("written").len() < 100);
        const { assert!(20_000u64 * 20_000 > MAX_IMAGE_PIXELS) };
        let e = load_image(&path).expect_err("refused");
        let text = e.to_string();
        assert!(matches!(e, Error::ImageRead { .. }), "{text}");
        assert!(
            text.contains("20000x20000") && text.contains("scale it down"),
            "{text}"
        );
    }

    #[test]
    fn folders_other_formats_and_garbage_are_clear_errors() {
        let dir = scratch("x.png").parent().expect("dir").to_path_buf();
        let e = load_image(&dir).expect_err("a folder");
        assert!(e.to_string().contains("folder"), "{e}");
        let bogus = scratch("bogus.png");
        std::fs::write(&bogus, "garbage").expect("write");
        let e = load_image(&bogus).expect_err("garbage");
        assert!(e.to_string().contains("not a PNG or JPEG"), "{e}");
        let px = [0u8; 12];
        let view = ImageView::new(&px, 2, 2, 6, PixelFormat::Bgr).expect("view");
        let e = save_image(scratch("a.bmp"), &view).expect_err("bmp");
        assert!(matches!(e, Error::ImageWrite { .. }), "{e}");
    }
}
