//! Infant growth: stature (supine crown-heel length) and body mass from 0 to 12 months, and the
//! segment lengths, breadths and masses derived from them.
//!
//! Sources:
//! - Growth curves: WHO Child Growth Standards (WHO Multicentre Growth Reference Study Group,
//!   2006), length-for-age and weight-for-age medians by month, the mean of boys and girls.
//!   The paper's 5-month model (Mori & Kuniyoshi 2007, section 3.1 and Fig. 1: 62.0 cm,
//!   7.0 kg) is smaller than the WHO median (65.0 cm, 7.2 kg): it is about -1.2 SD in length and
//!   on the weight median. A healthy infant tracks its percentile, so the model keeps the WHO
//!   curve's shape and scales it to pass through the paper's values at 5 months
//!   ([`STATURE_SCALE`], [`MASS_SCALE`]).
//! - Proportions at 5 months, from docs/DESIGN.md, "The infant body": AnthroKids growth fits
//!   (Snyder et al. 1977 data) for the head circumference (43 cm), shoulder-elbow (12.6 cm),
//!   elbow-hand (17.2 cm), hand (7.9 cm), rump-knee (16.3 cm), knee-sole (17.1 cm), foot
//!   (9.5 cm) and hip breadth (15.3 cm); Sun & Jensen (1994) segment-mass regressions at about
//!   22 weeks for the thigh (0.51 kg), shank (0.26 kg) and foot (0.10 kg); the head about a
//!   fifth of the body mass. Lengths are fractions of stature and masses fractions of body
//!   mass, held at their 5-month values over the age range (the head's share falls by a few
//!   per cent over the first year; that change is not modelled).

use core::fmt;

/// WHO length-for-age medians in cm, months 0..=12: boys.
const WHO_LENGTH_BOYS_CM: [f32; 13] =
    [49.9, 54.7, 58.4, 61.4, 63.9, 65.9, 67.6, 69.2, 70.6, 72.0, 73.3, 74.5, 75.7];
/// WHO length-for-age medians in cm, months 0..=12: girls.
const WHO_LENGTH_GIRLS_CM: [f32; 13] =
    [49.1, 53.7, 57.1, 59.8, 62.1, 64.0, 65.7, 67.3, 68.7, 70.1, 71.5, 72.8, 74.0];
/// WHO weight-for-age medians in kg, months 0..=12: boys.
const WHO_MASS_BOYS_KG: [f32; 13] =
    [3.3, 4.5, 5.6, 6.4, 7.0, 7.5, 7.9, 8.3, 8.6, 8.9, 9.2, 9.4, 9.6];
/// WHO weight-for-age medians in kg, months 0..=12: girls.
const WHO_MASS_GIRLS_KG: [f32; 13] =
    [3.2, 4.2, 5.1, 5.8, 6.4, 6.9, 7.3, 7.6, 7.9, 8.2, 8.5, 8.7, 8.9];

/// The paper's 5-month stature in m (section 3.1).
pub const PAPER_STATURE_M: f32 = 0.62;
/// The paper's 5-month body mass in kg (section 3.1).
pub const PAPER_MASS_KG: f32 = 7.0;
/// Stature scale: the paper's 62.0 cm over the WHO sex-averaged median at 5 months
/// (65.9 + 64.0) / 2 = 64.95 cm.
pub const STATURE_SCALE: f32 = 62.0 / 64.95;
/// Mass scale: the paper's 7.0 kg over the WHO sex-averaged median at 5 months
/// (7.5 + 6.9) / 2 = 7.2 kg.
pub const MASS_SCALE: f32 = 7.0 / 7.2;

/// Youngest age the body can be built for, in months.
pub const MIN_AGE_MONTHS: f32 = 0.0;
/// Oldest age the body can be built for, in months (the paper's range, section 3.1).
pub const MAX_AGE_MONTHS: f32 = 12.0;

/// An age outside [0, 12] months, or not a number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgeOutOfRange(pub f32);

impl fmt::Display for AgeOutOfRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "age {} months is outside the model's range [{MIN_AGE_MONTHS}, {MAX_AGE_MONTHS}]",
            self.0
        )
    }
}

impl std::error::Error for AgeOutOfRange {}

/// Linear interpolation in a monthly table at a fractional age in [0, 12].
fn monthly(table: &[f32; 13], age_months: f32) -> f32 {
    let i = (age_months.floor() as usize).min(11);
    let f = age_months - i as f32;
    table[i] + (table[i + 1] - table[i]) * f
}

/// Whole-body size and the segment dimensions of an infant at one age. Lengths in m, masses
/// in kg.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anthropometry {
    /// Age in months.
    pub age_months: f32,
    /// Supine crown-heel length, m.
    pub stature: f32,
    /// Body mass, kg.
    pub mass: f32,
    /// Head radius (a sphere of the head circumference: 43 cm at 5 months), m.
    pub head_radius: f32,
    /// From the head's centre to the top of the chest, m.
    pub neck: f32,
    /// Chest (thorax) length along the trunk, m.
    pub chest_length: f32,
    /// Abdomen length along the trunk, m.
    pub abdomen_length: f32,
    /// Pelvis length from the lumbar joint to the hip-joint line, m.
    pub pelvis_length: f32,
    /// Trunk breadth (left-right), m: chest about 14 cm at 5 months, so that the
    /// rounded-rectangle chest outline has the 41-43 cm chest circumference of a 5-month-old.
    pub trunk_breadth: f32,
    /// Trunk depth (antero-posterior), m: about 13 cm at 5 months.
    pub trunk_depth: f32,
    /// Hip breadth, m (15.3 cm at 5 months).
    pub hip_breadth: f32,
    /// Shoulder-elbow length, m (12.6 cm at 5 months).
    pub upper_arm: f32,
    /// Elbow-wrist length, m (elbow-hand 17.2 cm minus half the hand).
    pub forearm: f32,
    /// Hand length, m (7.9 cm at 5 months).
    pub hand: f32,
    /// Hip-knee length, m (rump-knee 16.3 cm minus the buttock behind the hip joint).
    pub thigh: f32,
    /// Knee-ankle length, m (knee-sole 17.1 cm minus the heel height).
    pub shank: f32,
    /// Ankle to sole (heel height), m.
    pub heel: f32,
    /// Foot length, m (9.5 cm at 5 months).
    pub foot: f32,
    /// Head mass, kg (a fifth of the body).
    pub head_mass: f32,
    /// Chest mass, kg.
    pub chest_mass: f32,
    /// Abdomen mass, kg.
    pub abdomen_mass: f32,
    /// Pelvis mass, kg.
    pub pelvis_mass: f32,
    /// One upper arm, kg.
    pub upper_arm_mass: f32,
    /// One forearm, kg.
    pub forearm_mass: f32,
    /// One hand, kg.
    pub hand_mass: f32,
    /// One thigh, kg (Sun & Jensen 1994: 0.51 kg at 22 weeks).
    pub thigh_mass: f32,
    /// One shank, kg (Sun & Jensen 1994: 0.26 kg).
    pub shank_mass: f32,
    /// One foot, kg (Sun & Jensen 1994: 0.10 kg).
    pub foot_mass: f32,
}

/// Fractions of stature along the supine crown-heel line, at 5 months. They sum to exactly 1,
/// so the assembled body's crown-heel length is the stature. In cm at 62 cm: vertex to head
/// centre 6.84 (the radius of a 43 cm circumference), head centre to chest top 5.6, chest
/// 11.0, abdomen 7.0, pelvis 4.6 (to the hip joints), thigh 12.2, shank 12.8, heel 2.0.
mod stature_fraction {
    pub const HEAD_RADIUS: f32 = 0.0684 / 0.62;
    pub const NECK: f32 = 0.056 / 0.62;
    pub const CHEST: f32 = 0.110 / 0.62;
    pub const ABDOMEN: f32 = 0.070 / 0.62;
    pub const PELVIS: f32 = 0.046 / 0.62;
    pub const THIGH: f32 = 0.122 / 0.62;
    pub const SHANK: f32 = 0.128 / 0.62;
    /// The remainder, so that the chain sums to the stature exactly.
    pub const HEEL: f32 = 1.0 - HEAD_RADIUS - NECK - CHEST - ABDOMEN - PELVIS - THIGH - SHANK;
}

/// Fractions of body mass at 5 months (7.0 kg): head 1.40 (a fifth), thigh 0.51, shank 0.26,
/// foot 0.10 (Sun & Jensen 1994), upper arm 0.20, forearm 0.14, hand 0.06 (the same regressions'
/// arm values, rounded), and the trunk the remainder, 3.06 kg, split chest 1.30, abdomen 0.80,
/// pelvis 0.96.
mod mass_fraction {
    pub const HEAD: f32 = 1.40 / 7.0;
    pub const UPPER_ARM: f32 = 0.20 / 7.0;
    pub const FOREARM: f32 = 0.14 / 7.0;
    pub const HAND: f32 = 0.06 / 7.0;
    pub const THIGH: f32 = 0.51 / 7.0;
    pub const SHANK: f32 = 0.26 / 7.0;
    pub const FOOT: f32 = 0.10 / 7.0;
    pub const CHEST: f32 = 1.30 / 7.0;
    pub const ABDOMEN: f32 = 0.80 / 7.0;
    /// The remainder, so that the segments sum to the body mass exactly.
    pub const PELVIS: f32 =
        1.0 - HEAD - CHEST - ABDOMEN - 2.0 * (UPPER_ARM + FOREARM + HAND + THIGH + SHANK + FOOT);
}

impl Anthropometry {
    /// The infant at `age_months` in [0, 12].
    pub fn at_age(age_months: f32) -> Result<Self, AgeOutOfRange> {
        if !(MIN_AGE_MONTHS..=MAX_AGE_MONTHS).contains(&age_months) {
            return Err(AgeOutOfRange(age_months));
        }
        let length_cm = 0.5
            * (monthly(&WHO_LENGTH_BOYS_CM, age_months)
                + monthly(&WHO_LENGTH_GIRLS_CM, age_months));
        let mass_kg = 0.5
            * (monthly(&WHO_MASS_BOYS_KG, age_months) + monthly(&WHO_MASS_GIRLS_KG, age_months));
        let s = length_cm * 0.01 * STATURE_SCALE;
        let m = mass_kg * MASS_SCALE;
        use mass_fraction as mf;
        use stature_fraction as sf;
        Ok(Self {
            age_months,
            stature: s,
            mass: m,
            head_radius: sf::HEAD_RADIUS * s,
            neck: sf::NECK * s,
            chest_length: sf::CHEST * s,
            abdomen_length: sf::ABDOMEN * s,
            pelvis_length: sf::PELVIS * s,
            trunk_breadth: 0.140 / 0.62 * s,
            trunk_depth: 0.130 / 0.62 * s,
            hip_breadth: 0.153 / 0.62 * s,
            upper_arm: 0.126 / 0.62 * s,
            forearm: (0.172 - 0.5 * 0.079) / 0.62 * s,
            hand: 0.079 / 0.62 * s,
            thigh: sf::THIGH * s,
            shank: sf::SHANK * s,
            heel: sf::HEEL * s,
            foot: 0.095 / 0.62 * s,
            head_mass: mf::HEAD * m,
            chest_mass: mf::CHEST * m,
            abdomen_mass: mf::ABDOMEN * m,
            pelvis_mass: mf::PELVIS * m,
            upper_arm_mass: mf::UPPER_ARM * m,
            forearm_mass: mf::FOREARM * m,
            hand_mass: mf::HAND * m,
            thigh_mass: mf::THIGH * m,
            shank_mass: mf::SHANK * m,
            foot_mass: mf::FOOT * m,
        })
    }

    /// The crown-heel chain: the sum of the lengths along the extended supine body, m. Equal
    /// to [`stature`](Self::stature) by construction of the fractions.
    pub fn crown_heel(&self) -> f32 {
        self.head_radius
            + self.neck
            + self.chest_length
            + self.abdomen_length
            + self.pelvis_length
            + self.thigh
            + self.shank
            + self.heel
    }

    /// The sum of the segment masses, kg. Equal to [`mass`](Self::mass) by construction.
    pub fn segment_mass_sum(&self) -> f32 {
        self.head_mass
            + self.chest_mass
            + self.abdomen_mass
            + self.pelvis_mass
            + 2.0
                * (self.upper_arm_mass
                    + self.forearm_mass
                    + self.hand_mass
                    + self.thigh_mass
                    + self.shank_mass
                    + self.foot_mass)
    }
}
