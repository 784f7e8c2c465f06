//! Topic and record names of scene logs, shared by every stage that reads or writes them.

/// Camera frames (`foxglove.CompressedImage` or `foxglove.RawImage`).
pub const CAMERA: &str = "/camera/image";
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
