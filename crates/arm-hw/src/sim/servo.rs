//! One simulated servo: its control table bytes, the rules for writing them, and a motion
//! model of the horn.

use crate::protocol::{Protocol, v1, v2};
use crate::tables::{Access, Area, Model, Register, ax12a, xl430};

/// Time a servo is deaf after a reboot, s.
pub const BOOT_TIME_S: f64 = 0.1;
/// Ambient temperature, deg C.
const AMBIENT_C: f64 = 30.0;
/// Thermal time constant, s.
const THERMAL_TAU_S: f64 = 300.0;
/// Acceleration limit of the horn without a profile, rad/s^2.
const MAX_ACCEL: f64 = 60.0;
/// Time a load above the torque limit must last before the overload alarm, s.
const OVERLOAD_AFTER_S: f64 = 0.5;
/// Static friction of the AX-12A's 254:1 gear train, as a fraction of stall torque: within
/// the compliance margin (no drive) a load below it does not turn the horn.
const GEAR_FRICTION: f64 = 0.1;
/// Supply voltage the stall torque and no-load speed are rated at, V.
const RATED_V: f64 = 12.0;

/// How a simulated AX-12A moves towards its goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Motion {
    /// A stiff proportional loop (the compliance slope as a spring): close to a perfect
    /// servo, the simulator's default.
    #[default]
    Ideal,
    /// Position control as the AX-12A e-manual describes it: no drive within the
    /// compliance margin, Punch at the margin, rising over the compliance slope to full
    /// drive; the drive and the load set the speed as in a DC motor (stall torque and
    /// no-load speed scale with the supply voltage), capped by Moving Speed (0 = the
    /// fastest the supply allows); the gear train's friction holds the horn in the dead
    /// band. XL430-W250 servos ignore it.
    Manual,
}

/// A hardware alarm a servo can raise (by itself or by fault injection).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Alarm {
    /// The load exceeds what the servo can hold.
    Overload,
    /// The temperature exceeds its limit.
    Overheating,
    /// The supply voltage is out of the limits.
    InputVoltage,
}

/// A simulated Dynamixel servo.
#[derive(Debug, Clone)]
pub struct SimServo {
    model: Model,
    mem: Vec<u8>,
    registered: Option<(u16, Vec<u8>)>,
    /// Horn angle, rad from tick 0.
    pos: f64,
    /// Horn speed, rad/s.
    vel: f64,
    temp: f64,
    /// Torque the servo must supply to hold its load (gravity), N m, in its own sense.
    pub(crate) external_torque: f64,
    /// Supply voltage, V.
    pub(crate) supply_v: f64,
    /// Latched alarms: v1 error bits (AX) or Hardware Error Status bits (X).
    hw_error: u8,
    overload_time: f64,
    deaf_until: f64,
    load_fraction: f64,
    realtime_ms: f64,
    motion: Motion,
    /// Extra heating of an injected fault, deg C per s.
    heat_fault_c_per_s: f64,
    /// Whether its cable is plugged in (an unplugged servo hears nothing).
    plugged: bool,
    /// Whether the input-voltage alarm was raised by the voltage limits (and so clears
    /// itself on the AX-12A when the voltage is back).
    voltage_out: bool,
    /// Writes carried out per EEPROM address (wear, and what a set-up changed).
    eeprom_writes: Vec<u32>,
    /// Hostile faults for the host's checks: see [`Stuck`].
    stuck: Stuck,
}

/// Faults that a host must notice by reading back (a worn or write-protected EEPROM, a
/// jammed horn that overloads again at once); none by default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stuck {
    /// EEPROM writes are acknowledged without error and not stored.
    pub eeprom: bool,
    /// A latched alarm stays latched through torque on/off and reboots.
    pub alarm: bool,
}

fn mem_get(mem: &[u8], r: &Register) -> i32 {
    r.decode(&mem[usize::from(r.address)..usize::from(r.end())])
}

fn mem_set(mem: &mut [u8], r: &Register, v: i32) {
    let b = r.encode(v);
    let a = usize::from(r.address);
    mem[a..a + usize::from(r.size)].copy_from_slice(&b[..usize::from(r.size)]);
}

impl SimServo {
    /// A servo of `model` with factory defaults, set to `id`, at its centre position.
    #[must_use]
    pub fn new(model: Model, id: u8) -> Self {
        let mut mem = vec![0u8; model.table_len()];
        for r in model.table() {
            mem_set(&mut mem, r, r.default);
        }
        let mut s = SimServo {
            model,
            mem,
            registered: None,
            pos: f64::from(model.centre_ticks()) * model.rad_per_tick(),
            vel: 0.0,
            temp: AMBIENT_C + 2.0,
            external_torque: 0.0,
            supply_v: 12.0,
            hw_error: 0,
            overload_time: 0.0,
            deaf_until: f64::NEG_INFINITY,
            load_fraction: 0.0,
            realtime_ms: 0.0,
            motion: Motion::Ideal,
            heat_fault_c_per_s: 0.0,
            plugged: true,
            eeprom_writes: vec![0; model.table_len()],
            voltage_out: false,
            stuck: Stuck::default(),
        };
        s.set(&model.roles().id, i32::from(id));
        s.refresh();
        s
    }

    /// The servo's model.
    #[must_use]
    pub fn model(&self) -> Model {
        self.model
    }

    /// Its current ID.
    #[must_use]
    pub fn id(&self) -> u8 {
        self.get(&self.model.roles().id) as u8
    }

    /// A register's value.
    #[must_use]
    pub fn get(&self, r: &Register) -> i32 {
        mem_get(&self.mem, r)
    }

    /// Set a register without the write rules (for tests and scenario set-up).
    pub fn set(&mut self, r: &Register, v: i32) {
        mem_set(&mut self.mem, r, v);
    }

    /// The control table bytes.
    #[must_use]
    pub fn memory(&self) -> &[u8] {
        &self.mem
    }

    /// Its baud rate, bit/s.
    #[must_use]
    pub fn baud(&self) -> u32 {
        self.model.baud_bps(self.get(&self.model.roles().baud_rate))
    }

    /// Its return delay, s.
    #[must_use]
    pub fn return_delay_s(&self) -> f64 {
        f64::from(
            self.model
                .return_delay_us(self.get(&self.model.roles().return_delay)),
        ) * 1e-6
    }

    /// Its status return level (0 ping only, 1 reads too, 2 everything).
    #[must_use]
    pub fn status_return_level(&self) -> u8 {
        self.get(&self.model.roles().status_return_level) as u8
    }

    /// The horn's position, ticks (continuous).
    #[must_use]
    pub fn position_ticks(&self) -> f64 {
        self.pos / self.model.rad_per_tick()
    }

    fn torque_on(&self) -> bool {
        self.get(&self.model.roles().torque_enable) != 0
    }

    /// Give it the faults of `stuck` (a hostile servo for the host's read-back checks).
    pub fn set_stuck(&mut self, stuck: Stuck) {
        self.stuck = stuck;
    }

    /// Move the horn by hand (only with torque off; returns whether it moved).
    pub fn move_by_hand(&mut self, ticks: f64) -> bool {
        if self.torque_on() {
            return false;
        }
        let (lo, hi) = self.model.position_range_ticks();
        self.pos = ticks.clamp(f64::from(lo), f64::from(hi)) * self.model.rad_per_tick();
        self.vel = 0.0;
        self.refresh();
        true
    }

    /// Whether it ignores the bus (booting after a reboot, or unplugged).
    #[must_use]
    pub fn is_deaf(&self, now: f64) -> bool {
        now < self.deaf_until || !self.plugged
    }

    /// Plug its cable in or pull it out (an unplugged servo hears nothing; its state is kept).
    pub fn set_plugged(&mut self, plugged: bool) {
        self.plugged = plugged;
    }

    /// Whether its cable is plugged in.
    #[must_use]
    pub fn is_plugged(&self) -> bool {
        self.plugged
    }

    /// Choose the motion model (AX-12A only; see [`Motion`]).
    pub fn set_motion(&mut self, motion: Motion) {
        self.motion = motion;
    }

    /// The motion model.
    #[must_use]
    pub fn motion(&self) -> Motion {
        self.motion
    }

    /// Inject a heating fault: the servo warms by `c_per_s` deg C per second on top of its
    /// load (0 ends the fault); past its Temperature Limit it raises the overheating alarm.
    pub fn set_heating_fault(&mut self, c_per_s: f64) {
        self.heat_fault_c_per_s = if c_per_s.is_finite() {
            c_per_s.max(0.0)
        } else {
            0.0
        };
    }

    /// Set its temperature, deg C (scenario set-up: a servo that is already hot).
    pub fn set_temperature_c(&mut self, c: f64) {
        if c.is_finite() {
            self.temp = c;
            self.refresh();
        }
    }

    /// How many writes have changed the EEPROM register `r` (written, not necessarily
    /// changed in value) since the servo was made.
    #[must_use]
    pub fn eeprom_writes(&self, r: &Register) -> u32 {
        self.eeprom_writes
            .get(usize::from(r.address))
            .copied()
            .unwrap_or(0)
    }

    /// Writes to any EEPROM register since the servo was made.
    #[must_use]
    pub fn eeprom_writes_total(&self) -> u32 {
        self.eeprom_writes.iter().sum()
    }

    /// Raise a hardware alarm: latched, and the torque goes off if the servo's shutdown
    /// setting says so (the default for overload and overheating).
    pub fn raise(&mut self, alarm: Alarm) {
        let (bit, shutdown) = match (self.model, alarm) {
            (Model::Ax12a, Alarm::Overload) => {
                (v1::error::OVERLOAD, self.get(&ax12a::SHUTDOWN) as u8)
            }
            (Model::Ax12a, Alarm::Overheating) => {
                (v1::error::OVERHEATING, self.get(&ax12a::SHUTDOWN) as u8)
            }
            (Model::Ax12a, Alarm::InputVoltage) => {
                (v1::error::INPUT_VOLTAGE, self.get(&ax12a::SHUTDOWN) as u8)
            }
            (Model::Xl430W250, Alarm::Overload) => {
                (xl430::HW_OVERLOAD, self.get(&xl430::SHUTDOWN) as u8)
            }
            (Model::Xl430W250, Alarm::Overheating) => {
                (xl430::HW_OVERHEATING, self.get(&xl430::SHUTDOWN) as u8)
            }
            (Model::Xl430W250, Alarm::InputVoltage) => {
                (xl430::HW_INPUT_VOLTAGE, self.get(&xl430::SHUTDOWN) as u8)
            }
        };
        self.hw_error |= bit;
        if shutdown & bit != 0 {
            let te = self.model.roles().torque_enable;
            self.set(&te, 0);
        }
        self.show_alarms();
    }

    /// Mirror the latched alarms into the Hardware Error Status register (X-series; the
    /// AX-12A reports them in each status packet only).
    fn show_alarms(&mut self) {
        if let Some(reg) = self.model.roles().hardware_error {
            let hw = self.hw_error;
            self.set(&reg, i32::from(hw));
        }
    }

    /// Latched alarm bits (AX: v1 error bits; X: Hardware Error Status).
    #[must_use]
    pub fn alarms(&self) -> u8 {
        self.hw_error
    }

    /// The status error byte for a reply carrying `instruction_error` (v1 bits or v2 number).
    #[must_use]
    pub fn status_error(&self, instruction_error: u8) -> u8 {
        match self.model.protocol() {
            Protocol::V1 => instruction_error | self.hw_error,
            Protocol::V2 => {
                instruction_error
                    | if self.hw_error != 0 {
                        v2::error::ALERT
                    } else {
                        0
                    }
            }
        }
    }

    fn err_access(&self) -> u8 {
        match self.model.protocol() {
            Protocol::V1 => v1::error::RANGE,
            Protocol::V2 => v2::error::ACCESS,
        }
    }

    /// Read `len` bytes at `address`, or the error (v1 bits / v2 number).
    ///
    /// # Errors
    /// The servo's error code for a range outside the table.
    pub fn read(&self, address: u16, len: u16) -> Result<&[u8], u8> {
        let end = usize::from(address) + usize::from(len);
        if len == 0 || end > self.mem.len() {
            return Err(self.err_access());
        }
        Ok(&self.mem[usize::from(address)..end])
    }

    /// Check a write as the real firmware does; returns the error code if refused.
    fn check_write(&self, address: u16, data: &[u8]) -> Result<(), u8> {
        let end = usize::from(address) + data.len();
        if data.is_empty() || end > self.mem.len() {
            return Err(self.err_access());
        }
        let v2p = self.model.protocol() == Protocol::V2;
        let mut scratch = self.mem.clone();
        scratch[usize::from(address)..end].copy_from_slice(data);
        for r in self.model.table() {
            let (a, e) = (usize::from(r.address), usize::from(r.end()));
            if e <= usize::from(address) || a >= end {
                continue;
            }
            if r.access == Access::R {
                return Err(self.err_access());
            }
            if v2p && (a < usize::from(address) || e > end) {
                return Err(v2::error::DATA_LENGTH);
            }
            if r.area == Area::Eeprom {
                if v2p && self.torque_on() {
                    return Err(v2::error::ACCESS);
                }
                if !v2p && self.get(&ax12a::LOCK) != 0 {
                    return Err(v1::error::RANGE);
                }
            }
            let v = mem_get(&scratch, r);
            if v < r.min || v > r.max {
                return Err(if v2p {
                    v2::error::DATA_RANGE
                } else {
                    v1::error::RANGE
                });
            }
        }
        // Goal position inside the position limits.
        let roles = self.model.roles();
        let g = roles.goal_position;
        if usize::from(g.address) < end && usize::from(g.end()) > usize::from(address) {
            let goal = mem_get(&scratch, &g);
            let lo = mem_get(&scratch, &roles.min_position);
            let hi = mem_get(&scratch, &roles.max_position);
            let wheel = !v2p && lo == 0 && hi == 0;
            let position_mode = v2p && self.get(&xl430::OPERATING_MODE) == 3;
            if (!v2p && !wheel || position_mode) && (goal < lo || goal > hi) {
                return Err(if v2p {
                    v2::error::DATA_LIMIT
                } else {
                    v1::error::ANGLE_LIMIT
                });
            }
        }
        // X-series: torque cannot be enabled with a hardware error latched.
        let te = roles.torque_enable;
        if v2p
            && self.hw_error != 0
            && usize::from(te.address) >= usize::from(address)
            && usize::from(te.address) < end
            && mem_get(&scratch, &te) != 0
        {
            return Err(v2::error::RESULT_FAIL);
        }
        Ok(())
    }

    /// Write `data` at `address` with the firmware's rules (read-only registers, ranges,
    /// position limits, EEPROM lock); nothing is written if any check fails.
    ///
    /// # Errors
    /// The servo's error code (v1 bits / v2 number).
    pub fn write(&mut self, address: u16, data: &[u8]) -> Result<(), u8> {
        self.check_write(address, data)?;
        let te = self.model.roles().torque_enable;
        let torque_was = self.torque_on();
        let a = usize::from(address);
        let before = self.stuck.eeprom.then(|| self.mem.clone());
        self.mem[a..a + data.len()].copy_from_slice(data);
        let end = a + data.len();
        if let Some(before) = before {
            for r in self.model.table() {
                let (ra, re) = (usize::from(r.address), usize::from(r.end()));
                if r.area == Area::Eeprom && ra < end && re > a {
                    self.mem[ra..re].copy_from_slice(&before[ra..re]);
                }
            }
        }
        for r in self.model.table() {
            let (ra, re) = (usize::from(r.address), usize::from(r.end()));
            if r.area == Area::Eeprom && ra < end && re > a {
                self.eeprom_writes[ra] += 1;
            }
        }
        if !torque_was && self.torque_on() && self.model == Model::Ax12a {
            // Re-enabling torque clears the AX-12A's latched overload/overheating shutdown.
            if !self.stuck.alarm {
                self.hw_error = 0;
            }
        }
        if !self.torque_on()
            && usize::from(te.address) >= a
            && usize::from(te.address) < a + data.len()
        {
            self.vel = 0.0;
        }
        Ok(())
    }

    /// Hold a write for a later action.
    ///
    /// # Errors
    /// As [`SimServo::write`] (checked now, applied at the action).
    pub fn reg_write(&mut self, address: u16, data: &[u8]) -> Result<(), u8> {
        self.check_write(address, data)?;
        self.registered = Some((address, data.to_vec()));
        self.set_registered(1);
        Ok(())
    }

    fn set_registered(&mut self, v: i32) {
        match self.model {
            Model::Ax12a => self.set(&ax12a::REGISTERED, v),
            Model::Xl430W250 => self.set(&xl430::REGISTERED_INSTRUCTION, v),
        }
    }

    /// Carry out a held reg write.
    ///
    /// # Errors
    /// The instruction error code when nothing is held; a write error.
    pub fn action(&mut self) -> Result<(), u8> {
        let Some((a, d)) = self.registered.take() else {
            return Err(match self.model.protocol() {
                Protocol::V1 => v1::error::INSTRUCTION,
                Protocol::V2 => v2::error::INSTRUCTION,
            });
        };
        self.set_registered(0);
        self.write(a, &d)
    }

    /// Reboot: RAM back to defaults, alarms cleared, torque off, deaf for [`BOOT_TIME_S`].
    pub fn reboot(&mut self, now: f64) {
        for r in self.model.table() {
            if r.area == Area::Ram {
                mem_set(&mut self.mem, r, r.default);
            }
        }
        if !self.stuck.alarm {
            self.hw_error = 0;
        }
        self.show_alarms();
        self.registered = None;
        self.vel = 0.0;
        self.overload_time = 0.0;
        self.deaf_until = now + BOOT_TIME_S;
        let g = self.model.roles().goal_position;
        let p = self.position_ticks().round() as i32;
        self.set(&g, p);
        self.refresh();
    }

    /// Factory reset: every register to its default; `keep_id` / `keep_baud` as the v2 modes.
    pub fn factory_reset(&mut self, keep_id: bool, keep_baud: bool, now: f64) {
        let roles = self.model.roles();
        let (id, baud) = (self.get(&roles.id), self.get(&roles.baud_rate));
        for r in self.model.table() {
            mem_set(&mut self.mem, r, r.default);
        }
        if keep_id {
            self.set(&roles.id, id);
        }
        if keep_baud {
            self.set(&roles.baud_rate, baud);
        }
        self.reboot(now);
    }

    /// Stiffness of the position loop, N m per rad.
    fn stiffness(&self) -> f64 {
        let stall = self.model.stall_torque_nm();
        match self.model {
            Model::Ax12a => {
                let slope = 0.5
                    * f64::from(
                        self.get(&ax12a::CW_COMPLIANCE_SLOPE)
                            + self.get(&ax12a::CCW_COMPLIANCE_SLOPE),
                    );
                stall / (slope.max(1.0) * self.model.rad_per_tick())
            }
            Model::Xl430W250 => {
                let p = f64::from(self.get(&xl430::POSITION_P_GAIN)).max(1.0);
                stall / (0.1 * 640.0 / p)
            }
        }
    }

    /// Advance the horn by `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        self.realtime_ms = (self.realtime_ms + dt * 1000.0) % 32768.0;
        if !self.torque_on() {
            self.vel = 0.0;
            self.load_fraction = 0.0;
            self.overload_time = 0.0;
        } else if self.model == Model::Ax12a && self.motion == Motion::Manual {
            self.step_manual(dt);
        } else {
            self.step_ideal(dt);
        }
        let rpt = self.model.rad_per_tick();
        let (lo, hi) = self.model.position_range_ticks();
        self.pos = self.pos.clamp(f64::from(lo) * rpt, f64::from(hi) * rpt);
        let t_target = AMBIENT_C + 45.0 * self.load_fraction * self.load_fraction;
        self.temp += (t_target - self.temp) * (dt / THERMAL_TAU_S).min(1.0);
        self.temp += self.heat_fault_c_per_s * dt;
        self.refresh();
        self.check_limits();
    }

    /// Torque capacity at the present supply, N m.
    fn capacity_nm(&self) -> f64 {
        let stall = self.model.stall_torque_nm();
        match self.model {
            Model::Ax12a => {
                stall * f64::from(self.get(&ax12a::TORQUE_LIMIT)) / 1023.0 * self.supply_scale()
            }
            Model::Xl430W250 => stall,
        }
    }

    /// The supply voltage over the rated 12 V (stall torque and speed scale with it).
    fn supply_scale(&self) -> f64 {
        (self.supply_v / RATED_V).clamp(0.0, 2.0)
    }

    /// Count the time spent above the torque capacity; raise the overload alarm after
    /// [`OVERLOAD_AFTER_S`].
    fn note_overload(&mut self, dt: f64, over: bool) {
        if over {
            self.overload_time += dt;
            if self.overload_time > OVERLOAD_AFTER_S {
                self.raise(Alarm::Overload);
            }
        } else {
            self.overload_time = 0.0;
        }
    }

    /// The stiff proportional loop of [`Motion::Ideal`] (and of the XL430-W250).
    fn step_ideal(&mut self, dt: f64) {
        let roles = self.model.roles();
        let rpt = self.model.rad_per_tick();
        let stall = self.model.stall_torque_nm();
        let capacity = match self.model {
            Model::Ax12a => stall * f64::from(self.get(&ax12a::TORQUE_LIMIT)) / 1023.0,
            Model::Xl430W250 => stall,
        };
        let goal = f64::from(self.get(&roles.goal_position)) * rpt;
        let k = self.stiffness();
        let hold = self.external_torque.clamp(-capacity, capacity);
        let target = goal - hold / k;
        let vmax = self.model.speed_limit_rad_s(self.get(&roles.speed_limit));
        let vmax = vmax * (1.0 - (self.external_torque.abs() / stall).min(0.95));
        let accel = match self.model {
            Model::Xl430W250 => {
                let a = self.get(&xl430::PROFILE_ACCELERATION);
                if a == 0 {
                    MAX_ACCEL
                } else {
                    (f64::from(a) * 214.577 * core::f64::consts::TAU / 3600.0).min(MAX_ACCEL)
                }
            }
            Model::Ax12a => MAX_ACCEL,
        };
        let v_des = ((target - self.pos) * 40.0).clamp(-vmax, vmax);
        let dv = (v_des - self.vel).clamp(-accel * dt, accel * dt);
        self.vel += dv;
        self.pos += self.vel * dt;
        // If the load exceeds the torque available, the joint sags.
        let over = self.external_torque.abs() > capacity;
        if over {
            self.pos -= (self.external_torque - hold) / k * dt.min(1.0);
        }
        self.note_overload(dt, over);
        self.load_fraction = ((hold + 0.002 * dv / dt) / stall).clamp(-1.0, 1.0);
    }

    /// The AX-12A's compliance control of [`Motion::Manual`].
    fn step_manual(&mut self, dt: f64) {
        let rpt = self.model.rad_per_tick();
        let stall = self.model.stall_torque_nm();
        let v_free = self.model.no_load_speed_rad_s();
        let scale = self.supply_scale();
        let e = f64::from(self.get(&ax12a::GOAL_POSITION)) - self.pos / rpt;
        // CCW is the direction of growing ticks.
        let (margin, slope) = if e >= 0.0 {
            (ax12a::CCW_COMPLIANCE_MARGIN, ax12a::CCW_COMPLIANCE_SLOPE)
        } else {
            (ax12a::CW_COMPLIANCE_MARGIN, ax12a::CW_COMPLIANCE_SLOPE)
        };
        let margin = f64::from(self.get(&margin));
        let slope = f64::from(self.get(&slope)).max(1.0);
        let punch = f64::from(self.get(&ax12a::PUNCH)) / 1023.0;
        let limit = f64::from(self.get(&ax12a::TORQUE_LIMIT)) / 1023.0;
        let drive = if e.abs() <= margin {
            0.0
        } else {
            e.signum() * (punch + (e.abs() - margin) / slope).min(1.0).min(limit)
        };
        // Torque at standstill against the load, then the DC motor's speed for it, less
        // the gear train's friction.
        let net = drive * scale * stall - self.external_torque;
        let friction = GEAR_FRICTION * stall;
        let v_ss = if net.abs() <= friction {
            0.0
        } else {
            net.signum() * v_free * (net.abs() - friction) / stall
        };
        let vmax = self
            .model
            .speed_limit_rad_s(self.get(&ax12a::MOVING_SPEED))
            .min(v_free)
            * scale;
        let v_ss = v_ss.clamp(-vmax, vmax);
        let dv = (v_ss - self.vel).clamp(-MAX_ACCEL * dt, MAX_ACCEL * dt);
        self.vel += dv;
        self.pos += self.vel * dt;
        let capacity = self.capacity_nm();
        self.note_overload(dt, self.external_torque.abs() > capacity + friction);
        self.load_fraction = (drive * scale - self.vel / v_free).clamp(-1.0, 1.0);
    }

    /// Raise the overheating alarm past the Temperature Limit; keep the input-voltage
    /// alarm in step with the voltage limits (live on the AX-12A, latched on the X-series).
    fn check_limits(&mut self) {
        let (t_lim, v_lo, v_hi, v_bit) = match self.model {
            Model::Ax12a => (
                ax12a::TEMPERATURE_LIMIT,
                ax12a::MIN_VOLTAGE_LIMIT,
                ax12a::MAX_VOLTAGE_LIMIT,
                v1::error::INPUT_VOLTAGE,
            ),
            Model::Xl430W250 => (
                xl430::TEMPERATURE_LIMIT,
                xl430::MIN_VOLTAGE_LIMIT,
                xl430::MAX_VOLTAGE_LIMIT,
                xl430::HW_INPUT_VOLTAGE,
            ),
        };
        let hot_bit = match self.model {
            Model::Ax12a => v1::error::OVERHEATING,
            Model::Xl430W250 => xl430::HW_OVERHEATING,
        };
        if self.temp > f64::from(self.get(&t_lim)) && self.hw_error & hot_bit == 0 {
            self.raise(Alarm::Overheating);
        }
        let v = self.get(&self.model.roles().present_voltage);
        let out = v < self.get(&v_lo) || v > self.get(&v_hi);
        if out && self.hw_error & v_bit == 0 {
            self.raise(Alarm::InputVoltage);
            self.voltage_out = true;
        } else if !out && self.voltage_out && self.model == Model::Ax12a {
            self.hw_error &= !v_bit;
            self.voltage_out = false;
        }
    }

    /// Write the physical state into the Present registers.
    fn refresh(&mut self) {
        let roles = self.model.roles();
        let rpt = self.model.rad_per_tick();
        let ticks = (self.pos / rpt).round() as i32;
        let speed = self.model.speed_raw(self.vel);
        let load = self.model.load_raw(self.load_fraction);
        let volts = ((self.supply_v - 0.3 * self.load_fraction.abs()) * 10.0).round() as i32;
        self.set(&roles.present_position, ticks);
        self.set(&roles.present_speed, speed);
        self.set(&roles.present_load, load);
        self.set(&roles.present_voltage, volts);
        self.set(&roles.present_temperature, self.temp.round() as i32);
        self.set(&roles.moving, i32::from(self.vel.abs() > 2.0 * rpt));
        if self.model == Model::Xl430W250 {
            self.set(&xl430::REALTIME_TICK, self.realtime_ms as i32);
            self.set(&xl430::PRESENT_PWM, (self.load_fraction * 885.0) as i32);
            self.set(&xl430::VELOCITY_TRAJECTORY, speed);
            self.set(&xl430::POSITION_TRAJECTORY, self.get(&xl430::GOAL_POSITION));
        }
        self.show_alarms();
    }

    /// Temperature, deg C.
    #[must_use]
    pub fn temperature_c(&self) -> f64 {
        self.temp
    }

    /// Supply current it draws, A (stall current at full load; AX-12A and XL430 draw
    /// about 1.5 A and 1.4 A at stall).
    #[must_use]
    pub fn current_a(&self) -> f64 {
        1.5 * self.load_fraction.abs() + 0.05
    }

    /// Set the supply voltage at its connector, V.
    pub fn set_supply_v(&mut self, volts: f64) {
        if volts.is_finite() {
            self.supply_v = volts.max(0.0);
        }
    }
}
