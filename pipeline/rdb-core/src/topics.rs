//! Topic and record names of scene logs, shared by every stage that reads or writes them.

/// Camera frames (`foxglove.CompressedImage` or `foxglove.RawImage`).
pub const CAMERA: &str = "/camera/image";
/// The camera's pinhole (`foxglove.CameraCalibration`), in review logs.
pub const CAMERA_CALIBRATION: &str = "/camera/calibration";
/// Per-frame agent states (`rdb.AgentStates`, JSON).
pub const AGENTS: &str = "/agents";
/// Agents drawn over the camera image (`foxglove.ImageAnnotations`).
pub const AGENTS_OVERLAY: &str = "/agents/overlay";
/// Agents on the ground plane (`foxglove.SceneUpdate`).
pub const AGENTS_WORLD: &str = "/agents/world";
/// The metadata record that describes the scene.
pub const SCENE_METADATA: &str = "scene";
/// The attachment holding the scene's reference frame.
pub const REFERENCE_ATTACHMENT: &str = "reference.png";
/// The image frame id of the camera.
pub const CAMERA_FRAME_ID: &str = "camera";
/// The ground-plane frame id.
pub const WORLD_FRAME_ID: &str = "world";
/// Scores per window and the final summary (`rdb.Metrics`, JSON), in review logs.
pub const METRICS: &str = "/metrics";
/// The 64x64 CLAHE frames R sees (`foxglove.RawImage`), in review logs.
pub const FRAMES_CLAHE: &str = "/frames/clahe";
/// R's reconstruction of each frame (`foxglove.RawImage`), in review logs.
pub const R_RECONSTRUCTION: &str = "/r/reconstruction";
/// D's imagined next frame, decoded by R (`foxglove.RawImage`), in review logs.
pub const D_IMAGINED: &str = "/d/imagined";

/// A model's predictions (`rdb.Prediction`, JSON), in review logs.
pub fn prediction(model: &str) -> String {
    format!("/prediction/{model}")
}

/// A model's predictions over the camera image (`foxglove.ImageAnnotations`).
pub fn prediction_overlay(model: &str) -> String {
    format!("/prediction/{model}/overlay")
}

/// A model's predictions on the ground plane (`foxglove.SceneUpdate`).
pub fn prediction_world(model: &str) -> String {
    format!("/prediction/{model}/world")
}

/// A model's predicted points as a point cloud, which Rerun's MCAP import
/// draws (it does not draw image annotations or scene updates).
pub fn prediction_points(model: &str) -> String {
    format!("/prediction/{model}/points")
}

/// A model's predicted points in the camera frame at unit depth
/// (`foxglove.PointCloud`), which `/camera/calibration` projects onto the
/// camera image: how Rerun draws predictions over the camera. Under
/// `/camera` so that one view's subtree holds the image and what it shows.
pub fn prediction_on_camera(model: &str) -> String {
    format!("/camera/prediction/{model}")
}
