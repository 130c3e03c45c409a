# Example of a user camera pose given by position + look-at point + up direction.
# Copy this file, measure your own set-up, and pass it as the camera preset
# (`CameraPoseConfig(preset="path/to/my_camera.yaml")`, or the converter's camera option).
#
# All values are in the SO-101 base frame (base_link: origin on the table under the first
# joint, x forward towards the workspace, y to the robot's left, z up), in metres.
#
#   position_m: where the camera's optical centre is (for a D435, about 12 mm behind the
#               front glass, at the left imager when looking at the front of the camera).
#   look_at_m:  any point on the optical axis, e.g. the centre of the workspace you aim at.
#   up:         a direction that should point up in the image (need not be exact: only its
#               component perpendicular to the optical axis is used; it must not be parallel
#               to the optical axis).
#
# The camera frame is built as: z_cam = norm(look_at - position) (forward),
# x_cam = norm(z_cam x up) (image right), y_cam = z_cam x x_cam (image down).
#
# This example: a camera on a tripod 30 cm behind and 50 cm above the base, centred on the
# arm, looking at a point 25 cm in front of the base on the table.
position_m: [-0.30, 0.0, 0.50]
look_at_m: [0.25, 0.0, 0.0]
up: [0.0, 0.0, 1.0]
