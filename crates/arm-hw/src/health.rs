//! The servos' health during a run: temperature and supply voltage checked against limits
//! at least once a second (from reads the run makes anyway, or one small read per cycle),
//! and a latched fault that stops every further goal until it is cleared.

use crate::tables::Model;

/// When a run must stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthLimits {
    /// Stop this many deg C below a servo's own Temperature Limit (before it cuts its
    /// torque and drops the arm).
    pub temperature_margin_c: f64,
    /// Lowest supply voltage at a servo, V.
    pub min_voltage_v: f64,
    /// Highest supply voltage at a servo, V.
    pub max_voltage_v: f64,
    /// Longest time between two checks of a servo, s.
    pub period_s: f64,
}

impl HealthLimits {
    /// The operating range of `model`'s e-manual (AX-12A 9-12 V, XL430-W250 6.5-12 V,
    /// both with 2 V of headroom above), a 3 deg C margin, a check every second.
    #[must_use]
    pub fn for_model(model: Model) -> Self {
        let min_voltage_v = match model {
            Model::Ax12a => 9.0,
            Model::Xl430W250 => 6.5,
        };
        HealthLimits {
            temperature_margin_c: 3.0,
            min_voltage_v,
            max_voltage_v: 14.0,
            period_s: 1.0,
        }
    }
}

/// What is wrong with a servo.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Cause {
    /// Too hot.
    Overheating {
        /// Its temperature, deg C.
        temperature_c: f64,
        /// Its Temperature Limit, deg C.
        limit_c: f64,
    },
    /// The supply voltage at the servo is out of range.
    Voltage {
        /// Measured, V.
        volts: f64,
        /// Lowest allowed, V.
        min: f64,
        /// Highest allowed, V.
        max: f64,
    },
    /// The servo raised a hardware alarm (overload, overheating, voltage).
    Alarm {
        /// In words.
        description: String,
    },
}

/// A servo's health fault: which one and why.
#[derive(Debug, Clone, PartialEq)]
pub struct HealthFault {
    /// Joint, 1-based (0 if the servo is not one of the arm's).
    pub joint: usize,
    /// Servo ID.
    pub id: u8,
    /// What is wrong.
    pub cause: Cause,
}

impl core::fmt::Display for HealthFault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let who = format!("joint {} (servo ID {})", self.joint, self.id);
        match &self.cause {
            Cause::Overheating {
                temperature_c,
                limit_c,
            } => write!(
                f,
                "{who} is at {temperature_c:.0} deg C, near its limit of {limit_c:.0} deg C; let it cool with the torque off and lighten its load (slower moves, shorter runs)"
            ),
            Cause::Voltage { volts, min, max } => write!(
                f,
                "{who} gets {volts:.1} V, outside {min:.1}-{max:.1} V; check the 12 V supply, its current rating and the power cable (a weak supply sags under load)"
            ),
            Cause::Alarm { description } => write!(
                f,
                "{who} reports {description}; remove the cause, then `arm-cli clear-alarms` (AX-12A: torque on again; X-series: reboot)"
            ),
        }
    }
}

/// One servo's last health reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoReading {
    /// Servo ID.
    pub id: u8,
    /// Present Temperature, deg C.
    pub temperature_c: f64,
    /// Present (input) voltage, V.
    pub voltage_v: f64,
    /// When it was read, s on the transport's clock.
    pub at_s: f64,
    /// The servo's Temperature Limit, deg C (the watch stops a run a margin below it).
    pub temperature_limit_c: f64,
    /// `true` if this reading was out of the limits (it tripped the watch).
    pub fault: bool,
}

/// The watch: limits, each servo's Temperature Limit, when each servo was last checked
/// (and what it read), and the latched fault.
#[derive(Debug, Clone, PartialEq)]
pub struct HealthWatch {
    /// The limits.
    pub limits: HealthLimits,
    temperature_limit_c: [f64; 4],
    last_check_s: [f64; 4],
    last: [Option<ServoReading>; 4],
    fault: Option<HealthFault>,
}

impl HealthWatch {
    /// A watch over four servos with these Temperature Limits (deg C).
    #[must_use]
    pub fn new(limits: HealthLimits, temperature_limit_c: [f64; 4]) -> Self {
        HealthWatch {
            limits,
            temperature_limit_c,
            last_check_s: [f64::NEG_INFINITY; 4],
            last: [None; 4],
            fault: None,
        }
    }

    /// Each joint's last reading (None until its servo was first checked), base to wrist.
    #[must_use]
    pub fn readings(&self) -> [Option<ServoReading>; 4] {
        self.last
    }

    /// The servo (index 0-3) that is due for a check at `now_s`, the longest overdue first.
    #[must_use]
    pub fn due(&self, now_s: f64) -> Option<usize> {
        (0..4)
            .filter(|&j| now_s - self.last_check_s[j] >= self.limits.period_s)
            .min_by(|&a, &b| self.last_check_s[a].total_cmp(&self.last_check_s[b]))
    }

    /// Check joint `j`'s servo (ID `id`) from its temperature (deg C) and voltage (V) read
    /// at `now_s`; a fault is latched and returned.
    ///
    /// # Errors
    /// The [`HealthFault`].
    pub fn check(
        &mut self,
        j: usize,
        id: u8,
        now_s: f64,
        temperature_c: f64,
        volts: f64,
    ) -> Result<(), HealthFault> {
        if j >= 4 {
            return Ok(());
        }
        self.last_check_s[j] = now_s;
        let limit_c = self.temperature_limit_c[j];
        let l = self.limits;
        let cause = if temperature_c >= limit_c - l.temperature_margin_c {
            Some(Cause::Overheating {
                temperature_c,
                limit_c,
            })
        } else if !(l.min_voltage_v..=l.max_voltage_v).contains(&volts) {
            Some(Cause::Voltage {
                volts,
                min: l.min_voltage_v,
                max: l.max_voltage_v,
            })
        } else {
            None
        };
        self.last[j] = Some(ServoReading {
            id,
            temperature_c,
            voltage_v: volts,
            at_s: now_s,
            temperature_limit_c: limit_c,
            fault: cause.is_some(),
        });
        match cause {
            Some(cause) => Err(self.trip(HealthFault {
                joint: j + 1,
                id,
                cause,
            })),
            None => Ok(()),
        }
    }

    /// Latch `fault` (the first one stays) and return the latched one.
    pub fn trip(&mut self, fault: HealthFault) -> HealthFault {
        self.fault.get_or_insert(fault).clone()
    }

    /// The latched fault, if any.
    #[must_use]
    pub fn fault(&self) -> Option<&HealthFault> {
        self.fault.as_ref()
    }

    /// Forget the latched fault (after the cause was removed).
    pub fn clear(&mut self) {
        self.fault = None;
    }
}

/// Clear the servos' latched alarms without an [`crate::arm::Arm`] (which refuses to
/// start with one): X-series servos with a Hardware Error Status are rebooted; AX-12A
/// servos get their torque enabled and disabled (which clears an overload or overheating
/// shutdown). Each servo is read again afterwards: an alarm that is still there (a jammed
/// horn, a supply out of range) is reported as not cleared. The arm is left with torque
/// off.
///
/// # Errors
/// A servo that does not answer.
pub fn recover<T: crate::Transport>(
    bus: &mut crate::bus::Bus<T>,
    cal: &crate::arm::Calibration,
) -> Result<Vec<Cleared>, crate::Error> {
    let mut done = Vec::new();
    for (j, c) in cal.joints.iter().enumerate() {
        let te = c.model.roles().torque_enable;
        let (before, after, how) = match c.model.roles().hardware_error {
            Some(hw) => {
                let bits = bus.read_reg(c.id, &hw)? as u8;
                if bits == 0 {
                    continue;
                }
                bus.reboot(c.id)?;
                let t = bus.transport().now()
                    + std::time::Duration::from_secs_f64(2.0 * crate::sim::BOOT_TIME_S);
                bus.transport_mut().sleep_until(t);
                let _ = bus.transport_mut().discard_input();
                let now = bus.read_reg(c.id, &hw)? as u8;
                (
                    crate::arm::describe_hw_error(bits),
                    (now != 0).then(|| crate::arm::describe_hw_error(now)),
                    "a reboot",
                )
            }
            None => {
                let _ = bus.ping(c.id)?;
                let bits = bus.alarm(c.id);
                let _ = bus.write_reg(c.id, &te, 1);
                bus.write_reg(c.id, &te, 0)?;
                if bits == 0 {
                    continue;
                }
                // The alarm bits come with every status: ping again for fresh ones.
                let _ = bus.ping(c.id)?;
                let now = bus.alarm(c.id);
                let name = |b| crate::error::describe_servo_error(crate::Protocol::V1, b);
                (name(bits), (now != 0).then(|| name(now)), "torque on and off again")
            }
        };
        done.push(Cleared {
            joint: j + 1,
            id: c.id,
            alarm: before,
            how,
            still: after,
        });
    }
    let _ = bus.take_alarm();
    Ok(done)
}

/// What [`recover`] did for one servo that had a latched alarm.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cleared {
    /// Joint, 1-based.
    pub joint: usize,
    /// Servo ID.
    pub id: u8,
    /// The alarm found.
    pub alarm: String,
    /// What was done.
    pub how: &'static str,
    /// The alarm read again afterwards, if any is still set: not cleared.
    pub still: Option<String>,
}

impl std::fmt::Display for Cleared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let who = format!("joint {} (servo ID {})", self.joint, self.id);
        match &self.still {
            None => write!(f, "{who}: {} cleared by {}", self.alarm, self.how),
            Some(now) => write!(
                f,
                "{who}: {} NOT cleared by {}: it still reports {now}; remove the cause (a jammed or overloaded joint, the supply) and power the servo off and on",
                self.alarm, self.how
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hot_and_low_voltage_trip_and_latch() {
        let mut w = HealthWatch::new(HealthLimits::for_model(Model::Ax12a), [70.0; 4]);
        assert_eq!(w.due(0.0), Some(0));
        assert!(w.check(0, 1, 0.0, 40.0, 12.0).is_ok());
        assert_ne!(w.due(0.5), Some(0), "checked half a second ago");
        let f = w.check(2, 3, 0.5, 68.0, 12.0).unwrap_err();
        assert_eq!((f.joint, f.id), (3, 3));
        assert!(f.to_string().contains("68 deg C"), "{f}");
        // The first fault stays latched.
        let g = w.check(1, 2, 0.6, 30.0, 7.5).unwrap_err();
        assert_eq!(g, f);
        w.clear();
        let v = w.check(1, 2, 0.7, 30.0, 7.5).unwrap_err();
        assert!(matches!(v.cause, Cause::Voltage { .. }), "{v}");
        assert!(v.to_string().contains("7.5 V"), "{v}");
        // The last readings are kept, per joint, with the time and whether they tripped.
        let r = w.readings();
        assert!(r[3].is_none(), "joint 4 was never checked");
        let j1 = r[0].expect("joint 1 was checked");
        assert_eq!(
            (j1.id, j1.temperature_c, j1.voltage_v, j1.at_s),
            (1, 40.0, 12.0, 0.0)
        );
        assert!(!j1.fault);
        let j2 = r[1].expect("joint 2 was checked");
        assert_eq!((j2.voltage_v, j2.at_s), (7.5, 0.7));
        assert!(j2.fault);
        assert!(r[2].is_some_and(|x| x.fault && x.temperature_c == 68.0));
    }
}
