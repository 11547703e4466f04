//! The simulator from Python: the built-in office rendered through any camera, with the pose and
//! room of every view (ground truth for experiments).

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::pose::Pose2;
use topomap_sim::render::{
    PANORAMA_HEIGHT, PANORAMA_WIDTH, RenderParams, cylindrical_spec, default_panorama,
};
use topomap_sim::survey::grid_poses;
use topomap_sim::world::{Scene, World, WorldParams};

use crate::camera::Camera;
use crate::errors::{invalid, py_err};

/// The simulator's built-in office (six offices and a corridor): `render(x, y, theta)` gives a
/// grey panorama (float32 in [0, 1], `(H, W)`) and its pose. World frame: metres, `x` east, `y`
/// north, `theta` the camera's heading in radians, counter-clockwise from `x`; the camera is
/// 1.2 m above the floor.
#[pyclass(module = "topomap", frozen)]
pub(crate) struct Office {
    world: World,
}

#[pymethods]
impl Office {
    #[new]
    fn new() -> PyResult<Office> {
        let world = World::new(&FloorPlan::office(), &WorldParams::default()).map_err(py_err)?;
        Ok(Office { world })
    }

    /// The rooms: dicts with `name`, `min` and `max` (corners `[x, y]`, metres), by room index.
    #[getter]
    fn rooms<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.world
            .plan()
            .rooms
            .iter()
            .map(|r| {
                let d = PyDict::new(py);
                d.set_item("name", &r.name)?;
                d.set_item("min", r.min.to_vec())?;
                d.set_item("max", r.max.to_vec())?;
                Ok(d)
            })
            .collect()
    }

    /// The index of the room at `(x, y)`, or None outside the building.
    fn room_at(&self, x: f64, y: f64) -> Option<usize> {
        self.world.plan().room_at([x, y])
    }

    /// The renderer's default panorama camera (cylindrical, 1024×256), as a `Camera` for
    /// `build`, `verify` and `localize`.
    #[getter]
    fn camera(&self) -> PyResult<Camera> {
        let c = default_panorama().map_err(py_err)?;
        Camera::make(cylindrical_spec(&c), PANORAMA_WIDTH, PANORAMA_HEIGHT)
    }

    /// Survey poses: a grid of `spacing` metres in every room, at least `margin` from the walls,
    /// headings drawn with `seed` (None: all 0). A list of `(x, y, theta, room)` tuples.
    #[pyo3(signature = (spacing=1.0, margin=0.4, seed=None))]
    fn survey(
        &self,
        spacing: f64,
        margin: f64,
        seed: Option<u64>,
    ) -> PyResult<Vec<(f64, f64, f64, usize)>> {
        Ok(grid_poses(self.world.plan(), spacing, margin, seed)
            .map_err(py_err)?
            .into_iter()
            .map(|s| (s.pose.x, s.pose.y, s.pose.theta, s.room))
            .collect())
    }

    /// Renders the view from `(x, y)` looking along `theta` through `camera` (default: the
    /// panorama camera, `Office.camera`), `supersample`² samples per pixel: a tuple of the grey
    /// image (float32 `(H, W)`, in [0, 1]) and the pose (a dict with `x`, `y`, `theta` and
    /// `room`). Raises InvalidParameter for a pose outside the building or against a wall. The
    /// GIL is released while it renders.
    #[pyo3(signature = (x, y, theta, camera=None, supersample=2))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        x: f64,
        y: f64,
        theta: f64,
        camera: Option<&Camera>,
        supersample: u32,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyDict>)> {
        let pose = Pose2::new(x, y, theta);
        let params = RenderParams {
            supersample,
            ..RenderParams::default()
        };
        let panorama = default_panorama().map_err(py_err)?;
        let view = py
            .detach(|| {
                let cam = match camera {
                    Some(c) => c.camera.as_dyn(),
                    None => &panorama,
                };
                self.world.render(&pose, cam, &Scene::default(), &params)
            })
            .map_err(py_err)?;
        let (w, h) = (view.image.width() as usize, view.image.height() as usize);
        let image = Array2::from_shape_vec((h, w), view.image.pixels().to_vec())
            .map_err(|e| invalid(format!("rendered image: {e}")))?;
        let d = PyDict::new(py);
        d.set_item("x", view.pose.x)?;
        d.set_item("y", view.pose.y)?;
        d.set_item("theta", view.pose.theta)?;
        d.set_item("room", view.room)?;
        Ok((image.into_pyarray(py), d))
    }

    fn __repr__(&self) -> String {
        format!("Office({} rooms)", self.world.plan().rooms.len())
    }
}
