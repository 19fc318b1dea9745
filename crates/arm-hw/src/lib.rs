//! Dynamixel servos for the DTU 34753 arm: Protocol 1.0 and 2.0 codecs, transports, the bus,
//! a faithful simulated servo bus, and the arm driver.
//!
//! - [`protocol`] and [`tables`] are `no_std` and allocation-free (build with
//!   `default-features = false`).
//! - With the default `std` feature: [`transport`] (the [`Transport`] trait and a serial
//!   port), [`bus`] ([`Bus`]: ping, scan, reads, writes, sync/bulk, retries), [`sim`]
//!   (simulated AX-12A / XL430-W250 servos on a virtual clock, and a pseudo-terminal
//!   server), and [`arm`] (calibration, limits, the trajectory follower).
//!
//! ```
//! # #[cfg(feature = "std")] {
//! use arm_hw::{arm::Arm, protocol::Protocol};
//! let mut arm = Arm::simulated(Protocol::V1).unwrap();
//! arm.torque_on().unwrap();
//! let q = arm_core::Joints::new(0.1, 1.5, -0.2, 0.0);
//! arm.command(&q).unwrap();
//! arm.wait(1.0).unwrap();
//! let at = arm.positions().unwrap();
//! assert!((at - q).abs().max() < 0.03);
//! # }
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

pub mod protocol;
pub mod tables;

/// Items that need the `std` feature: one `cfg` for them all.
macro_rules! with_std {
    ($($item:item)*) => {
        $(
            #[cfg(feature = "std")]
            $item
        )*
    };
}

with_std! {
    pub mod arm;
    pub mod bus;
    pub mod calibrate;
    pub mod doctor;
    mod error;
    pub mod health;
    pub mod ports;
    pub mod setup;
    pub mod sim;
    pub mod transport;

    pub use bus::Bus;
    pub use error::Error;
    pub use transport::Transport;
}

pub use protocol::Protocol;
pub use tables::Model;
