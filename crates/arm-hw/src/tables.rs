//! Declarative control tables of the supported servo models, with the unit conversions of
//! their registers. Raw register values (`_raw`, `_ticks`) are converted to SI only here.

use crate::protocol::Protocol;

/// Round half away from zero (`f64::round` needs std).
#[inline]
fn round(x: f64) -> f64 {
    libm::round(x)
}

/// Who may access a register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read only.
    R,
    /// Read and write.
    RW,
}

/// Where a register lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Area {
    /// Kept over power cycles; on X-series writable only with torque off.
    Eeprom,
    /// Reset to its default at power-on and reboot.
    Ram,
}

/// One register of a control table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Register {
    /// Its name in the e-manual.
    pub name: &'static str,
    /// Its address.
    pub address: u16,
    /// Its size in bytes (1, 2 or 4), little-endian.
    pub size: u8,
    /// Read only or read/write.
    pub access: Access,
    /// EEPROM or RAM.
    pub area: Area,
    /// Whether the raw value is two's complement signed.
    pub signed: bool,
    /// The factory default (raw).
    pub default: i32,
    /// Smallest value a write may set (raw).
    pub min: i32,
    /// Largest value a write may set (raw).
    pub max: i32,
}

impl Register {
    /// The register's value from its little-endian bytes (sign-extended when signed).
    #[must_use]
    pub fn decode(&self, bytes: &[u8]) -> i32 {
        let mut v: u32 = 0;
        for (k, b) in bytes.iter().take(usize::from(self.size)).enumerate() {
            v |= u32::from(*b) << (8 * k);
        }
        match (self.signed, self.size) {
            (true, 1) => i32::from(v as u8 as i8),
            (true, 2) => i32::from(v as u16 as i16),
            _ => v as i32,
        }
    }

    /// The little-endian bytes of `value` (the first `size` of the returned four).
    #[must_use]
    pub fn encode(&self, value: i32) -> [u8; 4] {
        value.to_le_bytes()
    }

    /// One past the register's last address.
    #[must_use]
    pub fn end(&self) -> u16 {
        self.address + u16::from(self.size)
    }
}

/// A speed-limit register value in units of `rpm_per_unit` for a limit in rad/s: at least
/// 1, and 0 (no limit) for a limit of `no_limit_from` units or more.
fn speed_limit_units(limit_rad_s: f64, rpm_per_unit: f64, no_limit_from: f64) -> i32 {
    let units = round(limit_rad_s.abs() * 60.0 / core::f64::consts::TAU / rpm_per_unit);
    if !units.is_finite() || units >= no_limit_from {
        0
    } else {
        (units as i32).max(1)
    }
}

macro_rules! table {
    ($(#[$m:meta])* $table:ident { $($(#[$rm:meta])* $konst:ident = ($name:literal, $addr:literal, $size:literal, $acc:ident, $area:ident, $signed:literal, $def:expr, $min:expr, $max:expr)),* $(,)? }) => {
        $( $(#[$rm])* pub const $konst: Register = Register {
            name: $name, address: $addr, size: $size, access: Access::$acc, area: Area::$area,
            signed: $signed, default: $def, min: $min, max: $max,
        }; )*
        $(#[$m])*
        pub const $table: &[Register] = &[$($konst),*];
    };
}

/// ROBOTIS AX-12A on Protocol 1.0 (model number 12).
pub mod ax12a {
    use super::{Access, Area, Register, round};

    table! {
        /// Every register, by address.
        TABLE {
            /// Model Number.
            MODEL_NUMBER = ("Model Number", 0, 2, R, Eeprom, false, 12, 12, 12),
            /// Firmware Version.
            FIRMWARE_VERSION = ("Firmware Version", 2, 1, R, Eeprom, false, 24, 0, 255),
            /// ID.
            ID = ("ID", 3, 1, RW, Eeprom, false, 1, 0, 253),
            /// Baud Rate: 2 Mbps / (value + 1).
            BAUD_RATE = ("Baud Rate", 4, 1, RW, Eeprom, false, 1, 0, 254),
            /// Return Delay Time, 2 us units.
            RETURN_DELAY_TIME = ("Return Delay Time", 5, 1, RW, Eeprom, false, 250, 0, 254),
            /// CW Angle Limit, ticks.
            CW_ANGLE_LIMIT = ("CW Angle Limit", 6, 2, RW, Eeprom, false, 0, 0, 1023),
            /// CCW Angle Limit, ticks.
            CCW_ANGLE_LIMIT = ("CCW Angle Limit", 8, 2, RW, Eeprom, false, 1023, 0, 1023),
            /// Temperature Limit, deg C.
            TEMPERATURE_LIMIT = ("Temperature Limit", 11, 1, RW, Eeprom, false, 70, 0, 99),
            /// Min Voltage Limit, 0.1 V.
            MIN_VOLTAGE_LIMIT = ("Min Voltage Limit", 12, 1, RW, Eeprom, false, 60, 50, 160),
            /// Max Voltage Limit, 0.1 V.
            MAX_VOLTAGE_LIMIT = ("Max Voltage Limit", 13, 1, RW, Eeprom, false, 140, 50, 160),
            /// Max Torque, 1/1023 of stall torque.
            MAX_TORQUE = ("Max Torque", 14, 2, RW, Eeprom, false, 1023, 0, 1023),
            /// Status Return Level: 0 ping only, 1 reads, 2 everything.
            STATUS_RETURN_LEVEL = ("Status Return Level", 16, 1, RW, Eeprom, false, 2, 0, 2),
            /// Alarm LED (error bits).
            ALARM_LED = ("Alarm LED", 17, 1, RW, Eeprom, false, 36, 0, 127),
            /// Shutdown (error bits that turn torque off).
            SHUTDOWN = ("Shutdown", 18, 1, RW, Eeprom, false, 36, 0, 127),
            /// Torque Enable.
            TORQUE_ENABLE = ("Torque Enable", 24, 1, RW, Ram, false, 0, 0, 1),
            /// LED.
            LED = ("LED", 25, 1, RW, Ram, false, 0, 0, 1),
            /// CW Compliance Margin, ticks.
            CW_COMPLIANCE_MARGIN = ("CW Compliance Margin", 26, 1, RW, Ram, false, 1, 0, 255),
            /// CCW Compliance Margin, ticks.
            CCW_COMPLIANCE_MARGIN = ("CCW Compliance Margin", 27, 1, RW, Ram, false, 1, 0, 255),
            /// CW Compliance Slope.
            CW_COMPLIANCE_SLOPE = ("CW Compliance Slope", 28, 1, RW, Ram, false, 32, 0, 254),
            /// CCW Compliance Slope.
            CCW_COMPLIANCE_SLOPE = ("CCW Compliance Slope", 29, 1, RW, Ram, false, 32, 0, 254),
            /// Goal Position, ticks.
            GOAL_POSITION = ("Goal Position", 30, 2, RW, Ram, false, 512, 0, 1023),
            /// Moving Speed, 0.111 rpm (0 = the fastest the supply allows, not stop).
            MOVING_SPEED = ("Moving Speed", 32, 2, RW, Ram, false, 0, 0, 2047),
            /// Torque Limit, 1/1023 of stall torque.
            TORQUE_LIMIT = ("Torque Limit", 34, 2, RW, Ram, false, 1023, 0, 1023),
            /// Present Position, ticks.
            PRESENT_POSITION = ("Present Position", 36, 2, R, Ram, false, 512, 0, 1023),
            /// Present Speed: bits 0-9 magnitude (0.111 rpm), bit 10 set = CW.
            PRESENT_SPEED = ("Present Speed", 38, 2, R, Ram, false, 0, 0, 2047),
            /// Present Load: bits 0-9 magnitude (1/1023 of stall), bit 10 set = CW.
            PRESENT_LOAD = ("Present Load", 40, 2, R, Ram, false, 0, 0, 2047),
            /// Present Voltage, 0.1 V.
            PRESENT_VOLTAGE = ("Present Voltage", 42, 1, R, Ram, false, 120, 0, 255),
            /// Present Temperature, deg C.
            PRESENT_TEMPERATURE = ("Present Temperature", 43, 1, R, Ram, false, 32, 0, 255),
            /// Registered (a reg write is pending).
            REGISTERED = ("Registered", 44, 1, R, Ram, false, 0, 0, 1),
            /// Moving.
            MOVING = ("Moving", 46, 1, R, Ram, false, 0, 0, 1),
            /// Lock: 1 locks the EEPROM until power-off.
            LOCK = ("Lock", 47, 1, RW, Ram, false, 0, 0, 1),
            /// Punch (minimum current).
            PUNCH = ("Punch", 48, 2, RW, Ram, false, 32, 0, 1023),
        }
    }

    /// Bytes in the control table.
    pub const TABLE_LEN: usize = 50;
    /// Present Position .. Present Temperature: one read gives the whole state.
    pub const STATE_BLOCK: (u16, u16) = (36, 8);
    /// Degrees per position tick: 300 deg over 1023 ticks.
    pub const DEG_PER_TICK: f64 = 300.0 / 1023.0;
    /// The centre tick (150 deg).
    pub const CENTRE_TICKS: i32 = 512;
    /// rpm per Moving Speed / Present Speed unit.
    pub const RPM_PER_UNIT: f64 = 0.111;
    /// Stall torque at 12 V, N m.
    pub const STALL_TORQUE_NM: f64 = 1.5;
    /// No-load speed at 12 V, rad/s (59 rpm).
    pub const NO_LOAD_SPEED_RAD_S: f64 = 59.0 * core::f64::consts::TAU / 60.0;

    /// Radians per position tick.
    #[must_use]
    pub fn rad_per_tick() -> f64 {
        DEG_PER_TICK.to_radians()
    }

    /// A signed speed (rad/s) from a Present Speed value.
    #[must_use]
    pub fn speed_rad_s(raw: i32) -> f64 {
        let mag = f64::from(raw & 0x3FF) * RPM_PER_UNIT * core::f64::consts::TAU / 60.0;
        if raw & 0x400 != 0 { -mag } else { mag }
    }

    /// A Present Speed value from a signed speed (rad/s).
    #[must_use]
    pub fn speed_raw(rad_s: f64) -> i32 {
        let mag =
            round(rad_s.abs() * 60.0 / core::f64::consts::TAU / RPM_PER_UNIT).min(1023.0) as i32;
        if rad_s < 0.0 { mag | 0x400 } else { mag }
    }

    /// The Moving Speed value (1..=1023) for a speed limit in rad/s; 0 (no limit) for a limit
    /// at or above the no-load speed.
    #[must_use]
    pub fn moving_speed_raw(limit_rad_s: f64) -> i32 {
        super::speed_limit_units(limit_rad_s, RPM_PER_UNIT, 1023.0)
    }

    /// A signed load as a fraction of stall torque from a Present Load value.
    #[must_use]
    pub fn load_fraction(raw: i32) -> f64 {
        let mag = f64::from(raw & 0x3FF) / 1023.0;
        if raw & 0x400 != 0 { -mag } else { mag }
    }

    /// A Present Load value from a signed fraction of stall torque.
    #[must_use]
    pub fn load_raw(fraction: f64) -> i32 {
        let mag = round(fraction.abs() * 1023.0).min(1023.0) as i32;
        if fraction < 0.0 { mag | 0x400 } else { mag }
    }

    /// Volts from a Present Voltage value.
    #[must_use]
    pub fn voltage_v(raw: i32) -> f64 {
        f64::from(raw) / 10.0
    }

    /// Baud rate (bit/s) of a Baud Rate value.
    #[must_use]
    pub fn baud_bps(raw: i32) -> u32 {
        2_000_000 / (raw.clamp(0, 254) as u32 + 1)
    }

    /// Microseconds of a Return Delay Time value.
    #[must_use]
    pub fn return_delay_us(raw: i32) -> u32 {
        2 * raw.clamp(0, 254) as u32
    }
}

/// ROBOTIS XL430-W250 on Protocol 2.0 (model number 1060).
pub mod xl430 {
    use super::{Access, Area, Register, round};

    table! {
        /// Every register, by address.
        TABLE {
            /// Model Number.
            MODEL_NUMBER = ("Model Number", 0, 2, R, Eeprom, false, 1060, 1060, 1060),
            /// Model Information.
            MODEL_INFORMATION = ("Model Information", 2, 4, R, Eeprom, false, 0, 0, 0),
            /// Firmware Version.
            FIRMWARE_VERSION = ("Firmware Version", 6, 1, R, Eeprom, false, 46, 0, 255),
            /// ID.
            ID = ("ID", 7, 1, RW, Eeprom, false, 1, 0, 252),
            /// Baud Rate: 0 9600, 1 57600, 2 115200, 3 1M, 4 2M, 5 3M, 6 4M, 7 4.5M.
            BAUD_RATE = ("Baud Rate", 8, 1, RW, Eeprom, false, 1, 0, 7),
            /// Return Delay Time, 2 us units.
            RETURN_DELAY_TIME = ("Return Delay Time", 9, 1, RW, Eeprom, false, 250, 0, 254),
            /// Drive Mode.
            DRIVE_MODE = ("Drive Mode", 10, 1, RW, Eeprom, false, 0, 0, 13),
            /// Operating Mode (3 = position control).
            OPERATING_MODE = ("Operating Mode", 11, 1, RW, Eeprom, false, 3, 1, 16),
            /// Secondary (shadow) ID.
            SECONDARY_ID = ("Secondary ID", 12, 1, RW, Eeprom, false, 255, 0, 255),
            /// Protocol Type.
            PROTOCOL_TYPE = ("Protocol Type", 13, 1, RW, Eeprom, false, 2, 1, 2),
            /// Homing Offset, ticks.
            HOMING_OFFSET = ("Homing Offset", 20, 4, RW, Eeprom, true, 0, -1_044_479, 1_044_479),
            /// Moving Threshold, 0.229 rpm.
            MOVING_THRESHOLD = ("Moving Threshold", 24, 4, RW, Eeprom, false, 10, 0, 1023),
            /// Temperature Limit, deg C.
            TEMPERATURE_LIMIT = ("Temperature Limit", 31, 1, RW, Eeprom, false, 72, 0, 100),
            /// Max Voltage Limit, 0.1 V.
            MAX_VOLTAGE_LIMIT = ("Max Voltage Limit", 32, 2, RW, Eeprom, false, 140, 60, 140),
            /// Min Voltage Limit, 0.1 V.
            MIN_VOLTAGE_LIMIT = ("Min Voltage Limit", 34, 2, RW, Eeprom, false, 60, 60, 140),
            /// PWM Limit.
            PWM_LIMIT = ("PWM Limit", 36, 2, RW, Eeprom, false, 885, 0, 885),
            /// Velocity Limit, 0.229 rpm.
            VELOCITY_LIMIT = ("Velocity Limit", 44, 4, RW, Eeprom, false, 265, 0, 1023),
            /// Max Position Limit, ticks.
            MAX_POSITION_LIMIT = ("Max Position Limit", 48, 4, RW, Eeprom, false, 4095, 0, 4095),
            /// Min Position Limit, ticks.
            MIN_POSITION_LIMIT = ("Min Position Limit", 52, 4, RW, Eeprom, false, 0, 0, 4095),
            /// Startup Configuration.
            STARTUP_CONFIGURATION = ("Startup Configuration", 60, 1, RW, Eeprom, false, 0, 0, 3),
            /// Shutdown (hardware error bits that turn torque off).
            SHUTDOWN = ("Shutdown", 63, 1, RW, Eeprom, false, 52, 0, 255),
            /// Torque Enable.
            TORQUE_ENABLE = ("Torque Enable", 64, 1, RW, Ram, false, 0, 0, 1),
            /// LED.
            LED = ("LED", 65, 1, RW, Ram, false, 0, 0, 1),
            /// Status Return Level: 0 ping only, 1 reads, 2 everything.
            STATUS_RETURN_LEVEL = ("Status Return Level", 68, 1, RW, Ram, false, 2, 0, 2),
            /// Registered Instruction.
            REGISTERED_INSTRUCTION = ("Registered Instruction", 69, 1, R, Ram, false, 0, 0, 1),
            /// Hardware Error Status (bit 0 voltage, 2 overheating, 3 encoder, 4 shock, 5 overload).
            HARDWARE_ERROR_STATUS = ("Hardware Error Status", 70, 1, R, Ram, false, 0, 0, 255),
            /// Velocity I Gain.
            VELOCITY_I_GAIN = ("Velocity I Gain", 76, 2, RW, Ram, false, 1000, 0, 16383),
            /// Velocity P Gain.
            VELOCITY_P_GAIN = ("Velocity P Gain", 78, 2, RW, Ram, false, 100, 0, 16383),
            /// Position D Gain.
            POSITION_D_GAIN = ("Position D Gain", 80, 2, RW, Ram, false, 4000, 0, 16383),
            /// Position I Gain.
            POSITION_I_GAIN = ("Position I Gain", 82, 2, RW, Ram, false, 0, 0, 16383),
            /// Position P Gain.
            POSITION_P_GAIN = ("Position P Gain", 84, 2, RW, Ram, false, 640, 0, 16383),
            /// Feedforward 2nd Gain.
            FEEDFORWARD_2ND_GAIN = ("Feedforward 2nd Gain", 88, 2, RW, Ram, false, 0, 0, 16383),
            /// Feedforward 1st Gain.
            FEEDFORWARD_1ST_GAIN = ("Feedforward 1st Gain", 90, 2, RW, Ram, false, 0, 0, 16383),
            /// Bus Watchdog, 20 ms units.
            BUS_WATCHDOG = ("Bus Watchdog", 98, 1, RW, Ram, false, 0, 0, 127),
            /// Goal PWM.
            GOAL_PWM = ("Goal PWM", 100, 2, RW, Ram, true, 885, -885, 885),
            /// Goal Velocity, 0.229 rpm.
            GOAL_VELOCITY = ("Goal Velocity", 104, 4, RW, Ram, true, 0, -265, 265),
            /// Profile Acceleration, 214.577 rev/min^2 (0 = infinite).
            PROFILE_ACCELERATION = ("Profile Acceleration", 108, 4, RW, Ram, false, 0, 0, 32767),
            /// Profile Velocity, 0.229 rpm (0 = infinite).
            PROFILE_VELOCITY = ("Profile Velocity", 112, 4, RW, Ram, false, 0, 0, 32767),
            /// Goal Position, ticks.
            GOAL_POSITION = ("Goal Position", 116, 4, RW, Ram, true, 2048, -1_048_575, 1_048_575),
            /// Realtime Tick, ms.
            REALTIME_TICK = ("Realtime Tick", 120, 2, R, Ram, false, 0, 0, 32767),
            /// Moving.
            MOVING = ("Moving", 122, 1, R, Ram, false, 0, 0, 1),
            /// Moving Status.
            MOVING_STATUS = ("Moving Status", 123, 1, R, Ram, false, 0, 0, 255),
            /// Present PWM.
            PRESENT_PWM = ("Present PWM", 124, 2, R, Ram, true, 0, -885, 885),
            /// Present Load, 0.1 % of stall torque.
            PRESENT_LOAD = ("Present Load", 126, 2, R, Ram, true, 0, -1000, 1000),
            /// Present Velocity, 0.229 rpm.
            PRESENT_VELOCITY = ("Present Velocity", 128, 4, R, Ram, true, 0, i32::MIN, i32::MAX),
            /// Present Position, ticks.
            PRESENT_POSITION = ("Present Position", 132, 4, R, Ram, true, 2048, i32::MIN, i32::MAX),
            /// Velocity Trajectory, 0.229 rpm.
            VELOCITY_TRAJECTORY = ("Velocity Trajectory", 136, 4, R, Ram, true, 0, i32::MIN, i32::MAX),
            /// Position Trajectory, ticks.
            POSITION_TRAJECTORY = ("Position Trajectory", 140, 4, R, Ram, true, 0, i32::MIN, i32::MAX),
            /// Present Input Voltage, 0.1 V.
            PRESENT_INPUT_VOLTAGE = ("Present Input Voltage", 144, 2, R, Ram, false, 120, 0, 65535),
            /// Present Temperature, deg C.
            PRESENT_TEMPERATURE = ("Present Temperature", 146, 1, R, Ram, false, 32, 0, 255),
            /// Backup Ready.
            BACKUP_READY = ("Backup Ready", 147, 1, R, Ram, false, 0, 0, 1),
        }
    }

    /// Bytes in the (modelled part of the) control table.
    pub const TABLE_LEN: usize = 148;
    /// Present Load .. Present Temperature: one read gives the whole state.
    pub const STATE_BLOCK: (u16, u16) = (126, 21);
    /// Degrees per position tick: 360 deg over 4096 ticks.
    pub const DEG_PER_TICK: f64 = 360.0 / 4096.0;
    /// The centre tick (180 deg).
    pub const CENTRE_TICKS: i32 = 2048;
    /// rpm per velocity unit.
    pub const RPM_PER_UNIT: f64 = 0.229;
    /// Stall torque at 12 V, N m.
    pub const STALL_TORQUE_NM: f64 = 1.5;
    /// No-load speed at 12 V, rad/s (61 rpm).
    pub const NO_LOAD_SPEED_RAD_S: f64 = 61.0 * core::f64::consts::TAU / 60.0;
    /// Hardware Error Status bit: input voltage.
    pub const HW_INPUT_VOLTAGE: u8 = 0x01;
    /// Hardware Error Status bit: overheating.
    pub const HW_OVERHEATING: u8 = 0x04;
    /// Hardware Error Status bit: motor encoder.
    pub const HW_ENCODER: u8 = 0x08;
    /// Hardware Error Status bit: electrical shock.
    pub const HW_ELECTRICAL_SHOCK: u8 = 0x10;
    /// Hardware Error Status bit: overload.
    pub const HW_OVERLOAD: u8 = 0x20;

    /// Radians per position tick.
    #[must_use]
    pub fn rad_per_tick() -> f64 {
        DEG_PER_TICK.to_radians()
    }

    /// rad/s from a velocity value.
    #[must_use]
    pub fn speed_rad_s(raw: i32) -> f64 {
        f64::from(raw) * RPM_PER_UNIT * core::f64::consts::TAU / 60.0
    }

    /// A velocity value from rad/s.
    #[must_use]
    pub fn speed_raw(rad_s: f64) -> i32 {
        round(rad_s * 60.0 / core::f64::consts::TAU / RPM_PER_UNIT) as i32
    }

    /// The Profile Velocity value for a speed limit in rad/s (0 = no limit).
    #[must_use]
    pub fn profile_velocity_raw(limit_rad_s: f64) -> i32 {
        super::speed_limit_units(limit_rad_s, RPM_PER_UNIT, 32767.0)
    }

    /// A signed fraction of stall torque from a Present Load value.
    #[must_use]
    pub fn load_fraction(raw: i32) -> f64 {
        f64::from(raw) / 1000.0
    }

    /// A Present Load value from a signed fraction of stall torque.
    #[must_use]
    pub fn load_raw(fraction: f64) -> i32 {
        round(fraction * 1000.0).clamp(-1000.0, 1000.0) as i32
    }

    /// Volts from a Present Input Voltage value.
    #[must_use]
    pub fn voltage_v(raw: i32) -> f64 {
        f64::from(raw) / 10.0
    }

    /// Baud rate (bit/s) of a Baud Rate value.
    #[must_use]
    pub fn baud_bps(raw: i32) -> u32 {
        match raw {
            0 => 9600,
            1 => 57_600,
            2 => 115_200,
            3 => 1_000_000,
            4 => 2_000_000,
            5 => 3_000_000,
            6 => 4_000_000,
            _ => 4_500_000,
        }
    }

    /// The Baud Rate value for a baud rate, if the servo has it.
    #[must_use]
    pub fn baud_raw(bps: u32) -> Option<i32> {
        (0..8).find(|&r| baud_bps(r) == bps)
    }

    /// Microseconds of a Return Delay Time value.
    #[must_use]
    pub fn return_delay_us(raw: i32) -> u32 {
        2 * raw.clamp(0, 254) as u32
    }
}

/// A supported servo model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
pub enum Model {
    /// ROBOTIS AX-12A (Protocol 1.0).
    #[cfg_attr(feature = "std", serde(rename = "AX-12A"))]
    Ax12a,
    /// ROBOTIS XL430-W250 (Protocol 2.0).
    #[cfg_attr(feature = "std", serde(rename = "XL430-W250"))]
    Xl430W250,
}

/// The registers the bus and the driver use, by role, for one model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roles {
    /// Model Number.
    pub model_number: Register,
    /// ID.
    pub id: Register,
    /// Baud Rate.
    pub baud_rate: Register,
    /// Return Delay Time.
    pub return_delay: Register,
    /// Lower position limit (AX: CW Angle Limit).
    pub min_position: Register,
    /// Upper position limit (AX: CCW Angle Limit).
    pub max_position: Register,
    /// Status Return Level.
    pub status_return_level: Register,
    /// Torque Enable.
    pub torque_enable: Register,
    /// Goal Position.
    pub goal_position: Register,
    /// Speed limit of position moves (AX: Moving Speed, X: Profile Velocity).
    pub speed_limit: Register,
    /// Present Position.
    pub present_position: Register,
    /// Present Speed / Velocity.
    pub present_speed: Register,
    /// Present Load.
    pub present_load: Register,
    /// Present (Input) Voltage.
    pub present_voltage: Register,
    /// Present Temperature.
    pub present_temperature: Register,
    /// Moving.
    pub moving: Register,
    /// Hardware Error Status (X-series only).
    pub hardware_error: Option<Register>,
}

impl Model {
    /// Every supported model.
    pub const ALL: [Model; 2] = [Model::Ax12a, Model::Xl430W250];

    /// The e-manual's name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Model::Ax12a => "AX-12A",
            Model::Xl430W250 => "XL430-W250",
        }
    }

    /// The value of its Model Number register.
    #[must_use]
    pub fn model_number(self) -> u16 {
        match self {
            Model::Ax12a => 12,
            Model::Xl430W250 => 1060,
        }
    }

    /// The model with this Model Number, if supported.
    #[must_use]
    pub fn from_model_number(n: u16) -> Option<Model> {
        Model::ALL.into_iter().find(|m| m.model_number() == n)
    }

    /// The protocol it speaks.
    #[must_use]
    pub fn protocol(self) -> Protocol {
        match self {
            Model::Ax12a => Protocol::V1,
            Model::Xl430W250 => Protocol::V2,
        }
    }

    /// Its control table.
    #[must_use]
    pub fn table(self) -> &'static [Register] {
        match self {
            Model::Ax12a => ax12a::TABLE,
            Model::Xl430W250 => xl430::TABLE,
        }
    }

    /// Bytes in its control table.
    #[must_use]
    pub fn table_len(self) -> usize {
        match self {
            Model::Ax12a => ax12a::TABLE_LEN,
            Model::Xl430W250 => xl430::TABLE_LEN,
        }
    }

    /// The register that covers `address`, if any.
    #[must_use]
    pub fn register_at(self, address: u16) -> Option<&'static Register> {
        self.table()
            .iter()
            .find(|r| r.address <= address && address < r.end())
    }

    /// Its registers by role.
    #[must_use]
    pub fn roles(self) -> Roles {
        match self {
            Model::Ax12a => Roles {
                model_number: ax12a::MODEL_NUMBER,
                id: ax12a::ID,
                baud_rate: ax12a::BAUD_RATE,
                return_delay: ax12a::RETURN_DELAY_TIME,
                min_position: ax12a::CW_ANGLE_LIMIT,
                max_position: ax12a::CCW_ANGLE_LIMIT,
                status_return_level: ax12a::STATUS_RETURN_LEVEL,
                torque_enable: ax12a::TORQUE_ENABLE,
                goal_position: ax12a::GOAL_POSITION,
                speed_limit: ax12a::MOVING_SPEED,
                present_position: ax12a::PRESENT_POSITION,
                present_speed: ax12a::PRESENT_SPEED,
                present_load: ax12a::PRESENT_LOAD,
                present_voltage: ax12a::PRESENT_VOLTAGE,
                present_temperature: ax12a::PRESENT_TEMPERATURE,
                moving: ax12a::MOVING,
                hardware_error: None,
            },
            Model::Xl430W250 => Roles {
                model_number: xl430::MODEL_NUMBER,
                id: xl430::ID,
                baud_rate: xl430::BAUD_RATE,
                return_delay: xl430::RETURN_DELAY_TIME,
                min_position: xl430::MIN_POSITION_LIMIT,
                max_position: xl430::MAX_POSITION_LIMIT,
                status_return_level: xl430::STATUS_RETURN_LEVEL,
                torque_enable: xl430::TORQUE_ENABLE,
                goal_position: xl430::GOAL_POSITION,
                speed_limit: xl430::PROFILE_VELOCITY,
                present_position: xl430::PRESENT_POSITION,
                present_speed: xl430::PRESENT_VELOCITY,
                present_load: xl430::PRESENT_LOAD,
                present_voltage: xl430::PRESENT_INPUT_VOLTAGE,
                present_temperature: xl430::PRESENT_TEMPERATURE,
                moving: xl430::MOVING,
                hardware_error: Some(xl430::HARDWARE_ERROR_STATUS),
            },
        }
    }

    /// Radians per position tick.
    #[must_use]
    pub fn rad_per_tick(self) -> f64 {
        match self {
            Model::Ax12a => ax12a::rad_per_tick(),
            Model::Xl430W250 => xl430::rad_per_tick(),
        }
    }

    /// The centre position, ticks.
    #[must_use]
    pub fn centre_ticks(self) -> i32 {
        match self {
            Model::Ax12a => ax12a::CENTRE_TICKS,
            Model::Xl430W250 => xl430::CENTRE_TICKS,
        }
    }

    /// The range of positions over one turn of the horn (AX: 0..=1023 over 300 deg).
    #[must_use]
    pub fn position_range_ticks(self) -> (i32, i32) {
        match self {
            Model::Ax12a => (0, 1023),
            Model::Xl430W250 => (0, 4095),
        }
    }

    /// Signed rad/s of a Present Speed / Velocity value.
    #[must_use]
    pub fn speed_rad_s(self, raw: i32) -> f64 {
        match self {
            Model::Ax12a => ax12a::speed_rad_s(raw),
            Model::Xl430W250 => xl430::speed_rad_s(raw),
        }
    }

    /// Signed Present Speed / Velocity value of rad/s.
    #[must_use]
    pub fn speed_raw(self, rad_s: f64) -> i32 {
        match self {
            Model::Ax12a => ax12a::speed_raw(rad_s),
            Model::Xl430W250 => xl430::speed_raw(rad_s),
        }
    }

    /// The speed-limit register value for a limit in rad/s (0 = no limit on both models).
    #[must_use]
    pub fn speed_limit_raw(self, limit_rad_s: f64) -> i32 {
        match self {
            Model::Ax12a => ax12a::moving_speed_raw(limit_rad_s),
            Model::Xl430W250 => xl430::profile_velocity_raw(limit_rad_s),
        }
    }

    /// The speed limit in rad/s of a speed-limit register value (0: the no-load speed).
    #[must_use]
    pub fn speed_limit_rad_s(self, raw: i32) -> f64 {
        let v = match self {
            Model::Ax12a => ax12a::speed_rad_s(raw & 0x3FF),
            Model::Xl430W250 => xl430::speed_rad_s(raw),
        };
        if raw == 0 {
            self.no_load_speed_rad_s()
        } else {
            v.abs().min(self.no_load_speed_rad_s())
        }
    }

    /// Signed fraction of stall torque of a Present Load value.
    #[must_use]
    pub fn load_fraction(self, raw: i32) -> f64 {
        match self {
            Model::Ax12a => ax12a::load_fraction(raw),
            Model::Xl430W250 => xl430::load_fraction(raw),
        }
    }

    /// Present Load value of a signed fraction of stall torque.
    #[must_use]
    pub fn load_raw(self, fraction: f64) -> i32 {
        match self {
            Model::Ax12a => ax12a::load_raw(fraction),
            Model::Xl430W250 => xl430::load_raw(fraction),
        }
    }

    /// Volts of a Present Voltage value.
    #[must_use]
    pub fn voltage_v(self, raw: i32) -> f64 {
        match self {
            Model::Ax12a => ax12a::voltage_v(raw),
            Model::Xl430W250 => xl430::voltage_v(raw),
        }
    }

    /// Baud rate of a Baud Rate value.
    #[must_use]
    pub fn baud_bps(self, raw: i32) -> u32 {
        match self {
            Model::Ax12a => ax12a::baud_bps(raw),
            Model::Xl430W250 => xl430::baud_bps(raw),
        }
    }

    /// The baud rates the servo's manual lists, bit/s (the AX-12A can be set to other
    /// divisors of 2 Mbps, which no adapter and no other servo on the course arm uses).
    #[must_use]
    pub fn baud_rates(self) -> &'static [u32] {
        match self {
            Model::Ax12a => &[
                9_600, 19_200, 57_600, 115_200, 200_000, 250_000, 400_000, 500_000, 1_000_000,
            ],
            Model::Xl430W250 => &[
                9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000,
            ],
        }
    }

    /// Whether the servo's manual lists `bps`.
    #[must_use]
    pub fn supports_baud(self, bps: u32) -> bool {
        self.baud_rates().contains(&bps)
    }

    /// The Baud Rate value for `bps` (AX-12A: the nearest divisor of 2 Mbps, within 3 %).
    #[must_use]
    pub fn baud_raw(self, bps: u32) -> Option<i32> {
        match self {
            Model::Ax12a => {
                if bps == 0 {
                    return None;
                }
                let raw = round(2_000_000.0 / f64::from(bps) - 1.0);
                if !(0.0..=254.0).contains(&raw) {
                    return None;
                }
                let actual = f64::from(ax12a::baud_bps(raw as i32));
                ((actual - f64::from(bps)).abs() / f64::from(bps) <= 0.03).then_some(raw as i32)
            }
            Model::Xl430W250 => xl430::baud_raw(bps),
        }
    }

    /// Microseconds of a Return Delay Time value.
    #[must_use]
    pub fn return_delay_us(self, raw: i32) -> u32 {
        match self {
            Model::Ax12a => ax12a::return_delay_us(raw),
            Model::Xl430W250 => xl430::return_delay_us(raw),
        }
    }

    /// Stall torque at 12 V, N m.
    #[must_use]
    pub fn stall_torque_nm(self) -> f64 {
        match self {
            Model::Ax12a => ax12a::STALL_TORQUE_NM,
            Model::Xl430W250 => xl430::STALL_TORQUE_NM,
        }
    }

    /// No-load speed at 12 V, rad/s.
    #[must_use]
    pub fn no_load_speed_rad_s(self) -> f64 {
        match self {
            Model::Ax12a => ax12a::NO_LOAD_SPEED_RAD_S,
            Model::Xl430W250 => xl430::NO_LOAD_SPEED_RAD_S,
        }
    }

    /// Address and length of the block Present Position..Present Temperature (the state).
    #[must_use]
    pub fn state_block(self) -> (u16, u16) {
        match self {
            Model::Ax12a => ax12a::STATE_BLOCK,
            Model::Xl430W250 => xl430::STATE_BLOCK,
        }
    }
}

impl core::fmt::Display for Model {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for Model {
    type Err = &'static str;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Model::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
            .ok_or("unknown servo model: use AX-12A or XL430-W250")
    }
}

/// How one joint's angle maps to its servo's position (the one place the formula is
/// written): `ticks = centre_ticks + direction * (q - q_centre) / rad_per_tick`. Used by the
/// arm's calibration and by the simulator's mount.
///
/// ```
/// use arm_hw::tables::{Model, TickMap};
/// let m = TickMap::new(Model::Ax12a, 512.0, 0.0, -1.0);
/// assert_eq!(m.ticks(0.0), 512.0);
/// assert!((m.angle(m.ticks(0.3)) - 0.3).abs() < 1e-12);
/// assert!(m.ticks(0.3) < 512.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickMap {
    /// Servo reading at `q_centre`, ticks.
    pub centre_ticks: f64,
    /// Joint angle at `centre_ticks`, rad.
    pub q_centre: f64,
    /// +1 if the joint angle grows with the ticks, -1 if it shrinks.
    pub direction: f64,
    /// Radians per tick of the servo model.
    pub rad_per_tick: f64,
}

impl TickMap {
    /// The mapping of a `model` servo reading `centre_ticks` at `q_centre` rad.
    #[must_use]
    pub fn new(model: Model, centre_ticks: f64, q_centre: f64, direction: f64) -> Self {
        TickMap {
            centre_ticks,
            q_centre,
            direction,
            rad_per_tick: model.rad_per_tick(),
        }
    }

    /// Servo ticks (continuous) at joint angle `q` rad.
    #[must_use]
    pub fn ticks(&self, q: f64) -> f64 {
        self.centre_ticks + self.direction * (q - self.q_centre) / self.rad_per_tick
    }

    /// Joint angle (rad) at servo position `ticks`.
    #[must_use]
    pub fn angle(&self, ticks: f64) -> f64 {
        self.q_centre + self.direction * (ticks - self.centre_ticks) * self.rad_per_tick
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_sorted_and_disjoint() {
        for m in Model::ALL {
            let t = m.table();
            for w in t.windows(2) {
                assert!(
                    w[0].end() <= w[1].address,
                    "{} overlaps {}",
                    w[0].name,
                    w[1].name
                );
            }
            let last = t.last().map(|r| usize::from(r.end())).unwrap_or(0);
            assert_eq!(last, m.table_len(), "{m}");
            for r in t {
                assert!(
                    r.min <= r.default && r.default <= r.max || r.access == Access::R,
                    "{}",
                    r.name
                );
            }
        }
    }

    #[test]
    fn spec_addresses() {
        // ARM.md: AX-12A Goal Position 30/2, Present Position 36/2; X: Goal 116/4, Present 132/4.
        let a = Model::Ax12a.roles();
        assert_eq!((a.goal_position.address, a.goal_position.size), (30, 2));
        assert_eq!(
            (a.present_position.address, a.present_position.size),
            (36, 2)
        );
        let x = Model::Xl430W250.roles();
        assert_eq!((x.goal_position.address, x.goal_position.size), (116, 4));
        assert_eq!(
            (x.present_position.address, x.present_position.size),
            (132, 4)
        );
        assert_eq!(x.hardware_error.map(|r| r.address), Some(70));
    }

    #[test]
    fn conversions() {
        // 0.29 deg per tick (rounded) and 0.111 rpm per speed unit.
        assert!((Model::Ax12a.rad_per_tick().to_degrees() - 0.29).abs() < 0.005);
        assert!(
            (ax12a::speed_rad_s(0x400 | 100) + 100.0 * 0.111 * 2.0 * core::f64::consts::PI / 60.0)
                .abs()
                < 1e-12
        );
        assert_eq!(
            ax12a::load_raw(ax12a::load_fraction(0x400 | 300)),
            0x400 | 300
        );
        assert_eq!(Model::Ax12a.baud_raw(1_000_000), Some(1));
        assert_eq!(Model::Ax12a.baud_raw(57_600), Some(34));
        assert_eq!(Model::Xl430W250.baud_raw(1_000_000), Some(3));
        assert_eq!(xl430::MODEL_NUMBER.decode(&[0x24, 0x04]), 1060);
        assert_eq!(xl430::PRESENT_LOAD.decode(&[0xFF, 0xFF]), -1);
        assert_eq!(Model::Ax12a.speed_limit_raw(100.0), 0);
    }
}
