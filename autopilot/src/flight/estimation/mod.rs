//! State estimation from the sensors only (being written).
