//! Terminal dashboard and teleop for the RoverHatGen2 (in progress).
