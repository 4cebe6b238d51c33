//! The extrinsics file: where the camera is. `knead calibrate camera` writes it;
//! `knead-camera` (Python) and `knead launch --check` read it. Every error names the file and
//! the field.
//!
//! ```toml
//! # knead camera extrinsics: camera (optical frame: x right, y down, z forward) → world
//! [extrinsics]
//! serial = ""                         # the camera it belongs to; "" = any
//! translation = [0.22, -0.18, 0.30]   # m: the optical centre in the world
//! rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # world_from_camera, row major
//! [fit]                               # written by `knead calibrate camera`
//! positions = 8
//! rms_mm = 0.3
//! max_mm = 0.6
//! ```

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

use crate::calibration::CameraPose;

/// A camera's extrinsics, as read from or written to the file.
#[derive(Debug, Clone, PartialEq)]
pub struct Extrinsics {
    /// The camera it belongs to ("" = any).
    pub serial: String,
    /// World-from-camera.
    pub pose: CameraPose,
    /// The calibration's figures, when it came from one.
    pub fit: Option<FitSummary>,
}

/// `[fit]`: how well the calibration that wrote the file fitted.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitSummary {
    /// Positions used.
    pub positions: usize,
    /// RMS residual (mm).
    pub rms_mm: f64,
    /// Largest residual (mm).
    pub max_mm: f64,
}

/// An extrinsics file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ExtrinsicsError {
    /// Unreadable (missing, no permission).
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown key or a wrong type.
    #[error("{path}:{line}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// A value out of range.
    #[error("{path}: {field}: {message}")]
    Field {
        /// The file.
        path: PathBuf,
        /// Dotted field.
        field: &'static str,
        /// What was expected.
        message: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileText {
    extrinsics: Section,
    fit: Option<FitSummary>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Section {
    #[serde(default)]
    serial: String,
    translation: [f64; 3],
    rotation: [[f64; 3]; 3],
}

/// How far from orthonormal a rotation may be (‖RᵀR − I‖ max entry).
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-6;

impl Extrinsics {
    /// Reads and validates `path`.
    pub fn load(path: &Path) -> Result<Self, ExtrinsicsError> {
        let text = std::fs::read_to_string(path).map_err(|source| ExtrinsicsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates file text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Self, ExtrinsicsError> {
        let file: FileText = toml::from_str(text).map_err(|e| ExtrinsicsError::Syntax {
            path: path.to_path_buf(),
            line: e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
                .unwrap_or(1),
            message: e.message().to_string(),
        })?;
        let field = |field, message: String| ExtrinsicsError::Field {
            path: path.to_path_buf(),
            field,
            message,
        };
        let s = file.extrinsics;
        if !s.translation.iter().all(|v| v.is_finite()) {
            return Err(field(
                "extrinsics.translation",
                format!("expected finite metres, got {:?}", s.translation),
            ));
        }
        if !s.rotation.iter().flatten().all(|v| v.is_finite()) {
            return Err(field(
                "extrinsics.rotation",
                "expected finite entries".into(),
            ));
        }
        let r = Matrix3::from_fn(|i, j| s.rotation[i][j]);
        let off = (r.transpose() * r - Matrix3::identity()).abs().max();
        if off > ORTHONORMAL_TOLERANCE || r.determinant() < 0.0 {
            return Err(field(
                "extrinsics.rotation",
                format!(
                    "expected a rotation (orthonormal, determinant +1): ‖RᵀR − I‖ = {off:.2e}, det = {:.6}",
                    r.determinant()
                ),
            ));
        }
        if let Some(f) = &file.fit
            && !(f.rms_mm.is_finite() && f.max_mm.is_finite() && f.rms_mm >= 0.0)
        {
            return Err(field("fit", "expected finite residuals".into()));
        }
        Ok(Self {
            serial: s.serial,
            pose: CameraPose {
                rotation: r,
                translation: Vector3::from(s.translation),
            },
            fit: file.fit,
        })
    }

    /// The file text.
    pub fn to_toml(&self) -> String {
        let r = &self.pose.rotation;
        let t = &self.pose.translation;
        let row = |i: usize| format!("[{:.12}, {:.12}, {:.12}]", r[(i, 0)], r[(i, 1)], r[(i, 2)]);
        let mut out = format!(
            "# knead camera extrinsics: camera (optical frame: x right, y down, z forward) → world\n\
             [extrinsics]\n\
             serial = {:?}\n\
             translation = [{:.9}, {:.9}, {:.9}]   # m: the optical centre in the world\n\
             rotation = [{}, {}, {}]   # world_from_camera, row major\n",
            self.serial,
            t.x,
            t.y,
            t.z,
            row(0),
            row(1),
            row(2)
        );
        if let Some(f) = &self.fit {
            out += &format!(
                "\n[fit]   # `knead calibrate camera`\npositions = {}\nrms_mm = {:.4}\nmax_mm = {:.4}\n",
                f.positions, f.rms_mm, f.max_mm
            );
        }
        out
    }
}
