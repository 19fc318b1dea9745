//! Frames from a camera (V4L2 device index or path) or from image files.

use std::path::{Path, PathBuf};

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio;

use crate::error::{Error, Result};
use crate::image::{Image, load_image};

/// Where frames come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// A V4L2 device by index (`0` is `/dev/video0`).
    Device(i32),
    /// A device path (`/dev/video2`) or a video file.
    Path(PathBuf),
    /// Image files, read in order.
    Files(Vec<PathBuf>),
}

impl Source {
    /// Parses a command-line word: digits are a device index, a folder means every
    /// `.png`/`.jpg`/`.jpeg`/`.bmp` in it (sorted), an image file is one file, anything
    /// else a device or video path.
    #[must_use]
    pub fn parse(s: &str) -> Source {
        if let Ok(i) = s.parse::<i32>() {
            return Source::Device(i);
        }
        let p = Path::new(s);
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .map(|rd| {
                    rd.filter_map(|e| e.ok().map(|e| e.path()))
                        .filter(|f| is_image(f))
                        .collect()
                })
                .unwrap_or_default();
            files.sort();
            return Source::Files(files);
        }
        if is_image(p) {
            return Source::Files(vec![p.to_path_buf()]);
        }
        Source::Path(p.to_path_buf())
    }
}

fn is_image(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
        matches!(
            e.to_ascii_lowercase().as_str(),
            "png" | "jpg" | "jpeg" | "bmp" | "tif" | "tiff"
        )
    })
}

/// An open source of frames.
pub struct Capture {
    name: String,
    inner: Inner,
}

enum Inner {
    Camera(videoio::VideoCapture),
    Files(std::vec::IntoIter<PathBuf>),
}

impl std::fmt::Debug for Capture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Capture")
            .field("source", &self.name)
            .finish()
    }
}

impl Capture {
    /// Opens a source. For a camera, asks for `width` x `height` when given.
    ///
    /// # Errors
    /// [`Error::NoCamera`] when no camera answers at that index or path, or the file list
    /// is empty.
    pub fn open(source: &Source, size: Option<(u32, u32)>) -> Result<Capture> {
        let (name, mut cap) = match source {
            Source::Files(files) => {
                if files.is_empty() {
                    return Err(Error::NoCamera {
                        device: "an empty list of image files".into(),
                    });
                }
                return Ok(Capture {
                    name: format!("{} image file(s)", files.len()),
                    inner: Inner::Files(files.clone().into_iter()),
                });
            }
            Source::Device(i) => {
                let name = format!("/dev/video{i}");
                if !Path::new(&name).exists() {
                    return Err(Error::NoCamera { device: name });
                }
                (name, videoio::VideoCapture::new(*i, videoio::CAP_V4L2)?)
            }
            Source::Path(p) => {
                let name = p.display().to_string();
                if !p.exists() {
                    return Err(Error::NoCamera { device: name });
                }
                let mut c = videoio::VideoCapture::default()?;
                c.open_file(p.as_os_str(), videoio::CAP_ANY)?;
                (name, c)
            }
        };
        if !cap.is_opened()? {
            return Err(Error::NoCamera { device: name });
        }
        if let Some((w, h)) = size {
            cap.set(videoio::CAP_PROP_FRAME_WIDTH, f64::from(w))?;
            cap.set(videoio::CAP_PROP_FRAME_HEIGHT, f64::from(h))?;
        }
        Ok(Capture {
            name,
            inner: Inner::Camera(cap),
        })
    }

    /// The next frame (BGR); `None` when a file list is used up.
    ///
    /// # Errors
    /// [`Error::NoFrame`] when a camera returns nothing, [`Error::ImageRead`] for a bad file.
    pub fn frame(&mut self) -> Result<Option<Image>> {
        match &mut self.inner {
            Inner::Files(it) => it.next().map(load_image).transpose(),
            Inner::Camera(cap) => {
                let mut m = Mat::default();
                if !cap.read(&mut m)? || m.empty() {
                    return Err(Error::NoFrame {
                        device: self.name.clone(),
                    });
                }
                Image::from_mat(&m).map(Some)
            }
        }
    }
}
