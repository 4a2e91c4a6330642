//! Where a step's wall time goes, phase by phase, as LAMMPS's "MPI task timing breakdown"
//! (Pair, Bond, Neigh, Modify, Other) reports it: the step is cut at a few points and the time
//! since the previous cut is booked to the phase that just ended, so the phases add up to the
//! whole step. The cost is a clock read per cut (a few tens of nanoseconds, a dozen cuts per
//! step); nothing a result depends on reads the clock.

use serde::Serialize;
use std::time::Instant;

/// The phases of a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// The pair kernel (conservative, and with velocity Verlet dissipative and random forces).
    Pair,
    /// The thermostat sweep (the Shardlow integrators).
    Sweep,
    /// Wrapping, sorting, binning and building the neighbour list, and the rebuild tests.
    Neighbour,
    /// Bond forces, and with bond substeps the substeps' kicks and drifts.
    Bonds,
    /// The rigid bodies: kicks, drifts, placing their beads, gathering their forces.
    Rigid,
    /// The excluded-volume cores of the bodies.
    Core,
    /// The free particles' kicks and drifts, and everything not booked elsewhere.
    Integrate,
}

/// Seconds spent in each [`Phase`] over `steps` steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PhaseTimes {
    /// Steps timed.
    pub steps: u64,
    /// [`Phase::Pair`] (s).
    pub pair: f64,
    /// [`Phase::Sweep`] (s).
    pub sweep: f64,
    /// [`Phase::Neighbour`] (s).
    pub neighbour: f64,
    /// [`Phase::Bonds`] (s).
    pub bonds: f64,
    /// [`Phase::Rigid`] (s).
    pub rigid: f64,
    /// [`Phase::Core`] (s).
    pub core: f64,
    /// [`Phase::Integrate`] (s).
    pub integrate: f64,
}

impl PhaseTimes {
    /// The phases' total (s).
    pub fn total(&self) -> f64 {
        self.pair + self.sweep + self.neighbour + self.bonds + self.rigid + self.core + self.integrate
    }

    fn slot(&mut self, phase: Phase) -> &mut f64 {
        match phase {
            Phase::Pair => &mut self.pair,
            Phase::Sweep => &mut self.sweep,
            Phase::Neighbour => &mut self.neighbour,
            Phase::Bonds => &mut self.bonds,
            Phase::Rigid => &mut self.rigid,
            Phase::Core => &mut self.core,
            Phase::Integrate => &mut self.integrate,
        }
    }
}

/// The running clock of a step: [`Self::cut`] books the time since the last cut.
#[derive(Clone, Debug)]
pub struct PhaseClock {
    last: Instant,
    times: PhaseTimes,
}

impl Default for PhaseClock {
    fn default() -> Self {
        Self { last: Instant::now(), times: PhaseTimes::default() }
    }
}

impl PhaseClock {
    /// Starts a step: the time since the last cut (between steps) is booked nowhere.
    pub fn begin(&mut self) {
        self.last = Instant::now();
    }

    /// Books the time since the last cut to `phase`.
    pub fn cut(&mut self, phase: Phase) {
        let now = Instant::now();
        *self.times.slot(phase) += (now - self.last).as_secs_f64();
        self.last = now;
    }

    /// Ends a step, booking the time since the last cut to `phase`.
    pub fn end(&mut self, phase: Phase) {
        self.cut(phase);
        self.times.steps += 1;
    }

    /// The times so far.
    pub fn times(&self) -> PhaseTimes {
        self.times
    }

    /// Forgets the times so far (after a warm-up).
    pub fn reset(&mut self) {
        self.times = PhaseTimes::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuts_add_up_to_the_step() {
        let mut c = PhaseClock::default();
        c.begin();
        std::thread::sleep(std::time::Duration::from_millis(2));
        c.cut(Phase::Pair);
        std::thread::sleep(std::time::Duration::from_millis(1));
        c.end(Phase::Sweep);
        let t = c.times();
        assert_eq!(t.steps, 1);
        assert!(t.pair >= 0.002 && t.sweep >= 0.001, "{t:?}");
        assert_eq!(t.total(), t.pair + t.sweep);
        c.reset();
        assert_eq!(c.times(), PhaseTimes::default());
    }
}
