//! [`WindshieldGlass`]: the glass geometry of one windshield, as a
//! component (rebuilt by the plugin whenever its settings change).

use crate::maths::glass::GlassGeometry;
use bevy::prelude::*;

/// The windshield's glass in the camera's eye frame (made by the plugin).
#[derive(Component, Debug, Clone, Deref)]
pub struct WindshieldGlass(pub(crate) GlassGeometry);

impl WindshieldGlass {
    /// The point of the glass's outer surface at glass coordinates `uv`
    /// (metres), in the camera's view space (Bevy's: −z forward), metres:
    /// for drawing blades and frames where the glass is.
    pub fn glass_point_in_view(&self, uv: Vec2) -> Vec3 {
        self.0.point_in_view(uv)
    }
}
