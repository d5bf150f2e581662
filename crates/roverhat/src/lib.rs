//! Host SDK for the RoverHatGen2 (in progress).
