//! Digital twin of the RoverHatGen2 (in progress).
