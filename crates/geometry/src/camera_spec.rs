//! Camera specs without an image size: what a user types once for a whole image folder.
//!
//! A [`CameraSpec`] holds a model's intrinsics; [`CameraSpec::for_size`] turns it into a camera
//! ([`AnyCamera`]) for an image of a given size. Grammar (`key=value` pairs, any order, whitespace
//! around keys and values ignored):
//!
//! - `pinhole:fx=…,fy=…,cx=…,cy=…[,k1=…,k2=…,k3=…,p1=…,p2=…]` — Brown–Conrady distortion
//!   coefficients default to 0;
//! - `cylindrical:f=…[,cy=…][,u0=…]` — a 360° panorama; `f` is the vertical focal length in pixels,
//!   `cy` the horizon row (default `(height − 1)/2`), `u0` the column that looks forward (default
//!   0). Azimuth grows with the column to the right (clockwise seen from above):
//!   `azimuth = 2π(u − u0)/width`; elevation `tan φ = (cy − v)/f`;
//! - `equirect` (or `equirectangular`) — forward at the centre column, longitude grows to the
//!   right, latitude up at the top.
//!
//! Pixel coordinates have pixel centres at integers (the centre of the top-left pixel is `(0, 0)`).
//! [`Display`](fmt::Display) writes a spec that parses back to the same value.
//!
//! ```
//! use topomap_geometry::camera_spec::CameraSpec;
//! use topomap_traits::CameraModel;
//!
//! let spec: CameraSpec = "cylindrical:f=163,u0=512".parse()?;
//! let camera = spec.for_size(1024, 256)?;
//! assert_eq!(camera.name(), "cylindrical");
//! assert_eq!(spec.to_string().parse::<CameraSpec>()?, spec);
//! let err = "pinhole:fx=500,fy=500,cx=320".parse::<CameraSpec>().unwrap_err();
//! assert!(err.to_string().contains("missing cy"));
//! # Ok::<(), topomap_geometry::GeometryError>(())
//! ```

use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;

use crate::GeometryError;
use crate::camera::{
    AnyCamera, Cylindrical, CylindricalParams, Equirectangular, Pinhole, PinholeParams,
};

/// Intrinsics of a camera model, without the image size (see the module docs for the grammar).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraSpec {
    /// A perspective camera with Brown–Conrady distortion.
    Pinhole {
        /// Horizontal focal length, pixels.
        fx: f64,
        /// Vertical focal length, pixels.
        fy: f64,
        /// Principal point column.
        cx: f64,
        /// Principal point row.
        cy: f64,
        /// Distortion coefficients `[k1, k2, k3, p1, p2]` (OpenCV's order).
        distortion: [f64; 5],
    },
    /// A 360° cylindrical panorama.
    Cylindrical {
        /// Vertical focal length, pixels.
        f: f64,
        /// Horizon row (`None`: `(height − 1)/2`).
        cy: Option<f64>,
        /// The column that looks forward.
        u0: f64,
    },
    /// A full-sphere equirectangular image.
    Equirect,
}

impl CameraSpec {
    /// The camera for an image of `width × height` pixels.
    ///
    /// Errors ([`GeometryError::InvalidParameter`]): a zero size, non-positive or non-finite focal
    /// lengths, non-finite values (as the camera constructors check them).
    pub fn for_size(&self, width: u32, height: u32) -> Result<AnyCamera, GeometryError> {
        match *self {
            CameraSpec::Pinhole {
                fx,
                fy,
                cx,
                cy,
                distortion: [k1, k2, k3, p1, p2],
            } => Pinhole::new(PinholeParams {
                width,
                height,
                fx,
                fy,
                cx,
                cy,
                k1,
                k2,
                k3,
                p1,
                p2,
            })
            .map(AnyCamera::Pinhole),
            CameraSpec::Cylindrical { f, cy, u0 } => {
                if width == 0 {
                    return Err(GeometryError::InvalidParameter(
                        "width and height must be nonzero, got width 0".into(),
                    ));
                }
                let mut params = CylindricalParams::new(width, height, f);
                if let Some(cy) = cy {
                    params.cy = cy;
                }
                params.azimuth_offset = -TAU * u0 / f64::from(width);
                Cylindrical::new(params).map(AnyCamera::Cylindrical)
            }
            CameraSpec::Equirect => {
                Equirectangular::new(width, height).map(AnyCamera::Equirectangular)
            }
        }
    }

    /// Whether an image of `width × height` pixels can have been taken with this camera, for
    /// spec strings given for a whole folder: a pinhole camera's principal point must lie in the
    /// central half of the image (a calibration made for another image size puts it elsewhere),
    /// an equirectangular image is twice as wide as high (±1 px), and a cylindrical panorama's
    /// pixels are square within a third (`2π f / width` in `[0.75, 1.33]`) with its horizon row
    /// inside the image.
    ///
    /// Errors ([`GeometryError::InvalidParameter`]) name the size and the spec's values.
    pub fn check_fits(&self, width: u32, height: u32) -> Result<(), GeometryError> {
        let (w, h) = (f64::from(width), f64::from(height));
        let fail = |msg: String| {
            Err(GeometryError::InvalidParameter(format!(
                "a {width}×{height} image does not fit camera {self}: {msg}"
            )))
        };
        match *self {
            CameraSpec::Pinhole { cx, cy, .. } => {
                let inside = |c: f64, n: f64| (0.25 * n..=0.75 * n).contains(&c);
                if !inside(cx, w) || !inside(cy, h) {
                    return fail(format!(
                        "its principal point ({cx}, {cy}) is not in the central half of the \
                         image — a calibration for another image size?"
                    ));
                }
            }
            CameraSpec::Equirect => {
                if (w - 2.0 * h).abs() > 1.0 {
                    return fail("an equirectangular image is twice as wide as high".into());
                }
            }
            CameraSpec::Cylindrical { f, cy, .. } => {
                let square = std::f64::consts::TAU * f / w;
                if !(0.75..=4.0 / 3.0).contains(&square) {
                    return fail(format!(
                        "f = {f} px gives {:.0} px for 360°, not the image's {width} — a \
                         spec for another image size?",
                        std::f64::consts::TAU * f
                    ));
                }
                let row = cy.unwrap_or(0.5 * h);
                if !(0.0..=h).contains(&row) {
                    return fail(format!("its horizon row {row} is outside the image"));
                }
            }
        }
        Ok(())
    }

    /// The spec of `model` with the given `key = value` fields (the parser's second half, for
    /// specs read from other formats such as a JSON object). Errors name the spec's bad part.
    pub fn from_fields(model: &str, fields: &[(&str, f64)]) -> Result<CameraSpec, GeometryError> {
        let fail = |msg: String| GeometryError::InvalidParameter(format!("camera {model}: {msg}"));
        let allowed: &[&str] = match model {
            "pinhole" => &["fx", "fy", "cx", "cy", "k1", "k2", "k3", "p1", "p2"],
            "cylindrical" => &["f", "cy", "u0"],
            "equirect" | "equirectangular" => &[],
            other => {
                return Err(GeometryError::InvalidParameter(format!(
                    "unknown camera model '{other}' (expected pinhole, cylindrical or equirect)"
                )));
            }
        };
        for (i, (k, v)) in fields.iter().enumerate() {
            if !allowed.contains(k) {
                return Err(fail(format!(
                    "unknown field '{k}' (expected {})",
                    if allowed.is_empty() {
                        "no fields".to_string()
                    } else {
                        allowed.join(", ")
                    }
                )));
            }
            if fields[..i].iter().any(|(k2, _)| k2 == k) {
                return Err(fail(format!("field '{k}' given twice")));
            }
            if !v.is_finite() {
                return Err(fail(format!("field '{k}' must be finite, got {v}")));
            }
        }
        let get = |key: &str| fields.iter().find(|(k, _)| *k == key).map(|&(_, v)| v);
        let need = |key: &str| get(key).ok_or_else(|| fail(format!("missing {key}")));
        Ok(match model {
            "pinhole" => {
                let spec = CameraSpec::Pinhole {
                    fx: need("fx")?,
                    fy: need("fy")?,
                    cx: need("cx")?,
                    cy: need("cy")?,
                    distortion: [
                        get("k1").unwrap_or(0.0),
                        get("k2").unwrap_or(0.0),
                        get("k3").unwrap_or(0.0),
                        get("p1").unwrap_or(0.0),
                        get("p2").unwrap_or(0.0),
                    ],
                };
                if let CameraSpec::Pinhole { fx, fy, .. } = spec
                    && !(fx > 0.0 && fy > 0.0)
                {
                    return Err(fail(format!("fx and fy must be positive, got {fx}, {fy}")));
                }
                spec
            }
            "cylindrical" => {
                let f = need("f")?;
                if !(f > 0.0) {
                    return Err(fail(format!("f must be positive, got {f}")));
                }
                CameraSpec::Cylindrical {
                    f,
                    cy: get("cy"),
                    u0: get("u0").unwrap_or(0.0),
                }
            }
            _ => CameraSpec::Equirect,
        })
    }

    /// Whether images of this camera wrap around horizontally (360° panoramas: the cylindrical and
    /// equirectangular models), so that features are extracted across the seam.
    pub fn wraps_horizontally(&self) -> bool {
        matches!(self, CameraSpec::Cylindrical { .. } | CameraSpec::Equirect)
    }

    /// The model name of the spec (`pinhole`, `cylindrical`, `equirect`).
    pub fn model(&self) -> &'static str {
        match self {
            CameraSpec::Pinhole { .. } => "pinhole",
            CameraSpec::Cylindrical { .. } => "cylindrical",
            CameraSpec::Equirect => "equirect",
        }
    }
}

impl FromStr for CameraSpec {
    type Err = GeometryError;

    /// Parses the grammar of the module docs; errors quote the spec and name the bad part.
    fn from_str(spec: &str) -> Result<Self, Self::Err> {
        let fail =
            |msg: String| GeometryError::InvalidParameter(format!("camera spec '{spec}': {msg}"));
        let (model, rest) = match spec.split_once(':') {
            Some((m, r)) => (m.trim(), r.trim()),
            None => (spec.trim(), ""),
        };
        let mut fields = Vec::new();
        if !rest.is_empty() {
            for part in rest.split(',') {
                let Some((k, v)) = part.split_once('=') else {
                    return Err(fail(format!("'{}' is not key=value", part.trim())));
                };
                let (k, v) = (k.trim(), v.trim());
                let value = v
                    .parse::<f64>()
                    .map_err(|_| fail(format!("value of {k}, '{v}', is not a number")))?;
                fields.push((k, value));
            }
        }
        CameraSpec::from_fields(model, &fields).map_err(|e| match e {
            GeometryError::InvalidParameter(m) => fail(
                m.split_once(": ")
                    .map_or(m.clone(), |(_, rest)| rest.to_string()),
            ),
            other => other,
        })
    }
}

impl fmt::Display for CameraSpec {
    /// Writes a spec that [`FromStr`] parses back to this value (`{}` of an `f64` round-trips).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            CameraSpec::Pinhole {
                fx,
                fy,
                cx,
                cy,
                distortion,
            } => {
                write!(f, "pinhole:fx={fx},fy={fy},cx={cx},cy={cy}")?;
                if distortion.iter().any(|&d| d != 0.0) {
                    let [k1, k2, k3, p1, p2] = distortion;
                    write!(f, ",k1={k1},k2={k2},k3={k3},p1={p1},p2={p2}")?;
                }
                Ok(())
            }
            CameraSpec::Cylindrical { f: focal, cy, u0 } => {
                write!(f, "cylindrical:f={focal}")?;
                if let Some(cy) = cy {
                    write!(f, ",cy={cy}")?;
                }
                if u0 != 0.0 {
                    write!(f, ",u0={u0}")?;
                }
                Ok(())
            }
            CameraSpec::Equirect => f.write_str("equirect"),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_camera_refuses_images_of_another_size() {
        let pin: CameraSpec = "pinhole:fx=500,fy=500,cx=319.5,cy=239.5".parse().unwrap();
        pin.check_fits(640, 480).unwrap();
        let e = pin.check_fits(1920, 1080).unwrap_err().to_string();
        assert!(e.contains("1920×1080") && e.contains("319.5"), "{e}");
        assert!(pin.check_fits(320, 240).is_err());
        let cyl: CameraSpec = "cylindrical:f=163".parse().unwrap();
        cyl.check_fits(1024, 256).unwrap();
        assert!(cyl.check_fits(2048, 512).is_err());
        let cyl_row: CameraSpec = "cylindrical:f=163,cy=300".parse().unwrap();
        assert!(cyl_row.check_fits(1024, 256).is_err());
        let eq = CameraSpec::Equirect;
        eq.check_fits(2048, 1024).unwrap();
        eq.check_fits(2049, 1024).unwrap();
        assert!(eq.check_fits(1024, 256).is_err());
    }

    use nalgebra::{Point2, Vector3};
    use topomap_traits::CameraModel;

    #[test]
    fn cylindrical_u0_looks_forward_and_azimuth_grows_to_the_right() {
        let cam = "cylindrical:f=163,u0=100".parse::<CameraSpec>().unwrap();
        let c = cam.for_size(1000, 200).unwrap();
        let fwd = c.bearing(Point2::new(100.0, 99.5)).unwrap();
        assert!((fwd.into_inner() - Vector3::z()).norm() < 1e-12);
        // A quarter of the width to the right is +x (right), clockwise seen from above.
        let right = c.bearing(Point2::new(350.0, 99.5)).unwrap();
        assert!((right.into_inner() - Vector3::x()).norm() < 1e-12);
        // Elevation: tan φ = (cy − v)/f, up is −y.
        let up = c.bearing(Point2::new(100.0, 99.5 - 163.0)).unwrap();
        assert!((up.y + up.z).abs() < 1e-12 && up.y < 0.0);
    }

    #[test]
    fn pinhole_and_equirect_parse_and_round_trip() {
        for s in [
            "pinhole:fx=500,fy=510,cx=319.5,cy=239.5",
            "pinhole: fx = 500 , fy=500, cx=1, cy=2, k1=-0.2, p2=0.001",
            "cylindrical:f=163,cy=120",
            "equirect",
            "equirectangular",
        ] {
            let spec: CameraSpec = s.parse().unwrap();
            assert_eq!(spec.to_string().parse::<CameraSpec>().unwrap(), spec, "{s}");
            spec.for_size(640, 480).unwrap();
        }
        let e = "equirect"
            .parse::<CameraSpec>()
            .unwrap()
            .for_size(1024, 512)
            .unwrap();
        let fwd = e.bearing(Point2::new(511.5, 255.5)).unwrap();
        assert!((fwd.into_inner() - Vector3::z()).norm() < 1e-12);
        let top = e.bearing(Point2::new(511.5, 0.0)).unwrap();
        assert!(top.y < -0.99, "latitude is up at the top");
    }

    #[test]
    fn bad_specs_name_the_bad_part() {
        for (s, needle) in [
            ("fisheye:f=1", "unknown camera model 'fisheye'"),
            ("pinhole:fx=500,fy=500,cx=320", "missing cy"),
            (
                "pinhole:fx=a,fy=500,cx=320,cy=1",
                "value of fx, 'a', is not a number",
            ),
            (
                "pinhole:fx=-5,fy=500,cx=320,cy=1",
                "fx and fy must be positive",
            ),
            ("cylindrical:f=163,zz=1", "unknown field 'zz'"),
            ("cylindrical:f=163,f=2", "given twice"),
            ("cylindrical:163", "'163' is not key=value"),
            ("cylindrical:f=0", "f must be positive"),
            ("equirect:f=1", "unknown field 'f'"),
            ("cylindrical:f=inf", "must be finite"),
        ] {
            let e = s.parse::<CameraSpec>().unwrap_err().to_string();
            assert!(e.contains(needle), "{s}: {e}");
            if !s.starts_with("fisheye") {
                assert!(e.contains(s), "{s}: the message quotes the spec: {e}");
            }
        }
        let spec: CameraSpec = "cylindrical:f=163".parse().unwrap();
        assert!(spec.for_size(0, 10).is_err());
    }
}
