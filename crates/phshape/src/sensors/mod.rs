//! Sensor models: IMU frame calibration.

pub mod calibration;
