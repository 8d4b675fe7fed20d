//! The fault space of a sweep: which simulator faults are drawn, from which distribution,
//! parsed from a line such as
//! `base_error = [uniform(-0.1, 0.1), uniform(-0.1, 0.1), uniform(-0.05, 0.05)]; camera_noise_px = uniform(0, 1)`.

use crate::bounds::{self, Range};
use crate::exec::Faults;
use crate::vision::standard_normal_pair;
use crate::{Error, Result};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A fault a sweep can draw: the simulator option of the same name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// `base_error`: `[dx, dy, dθ]`.
    BaseError,
    /// `slip`: translation then rotation vector, 6 numbers.
    Slip,
    /// `camera_noise_px`.
    CameraNoise,
    /// `latency` (s).
    Latency,
    /// `camera_rate` (Hz).
    CameraRate,
    /// `drop_rate`.
    DropRate,
    /// `link_lost_at` (s).
    LinkLostAt,
    /// `occlusion`: 0 (off) or 1 (on).
    Occlusion,
}

const KEYS: &[(&str, Key)] = &[
    ("base_error", Key::BaseError),
    ("slip", Key::Slip),
    ("camera_noise_px", Key::CameraNoise),
    ("latency", Key::Latency),
    ("camera_rate", Key::CameraRate),
    ("drop_rate", Key::DropRate),
    ("link_lost_at", Key::LinkLostAt),
    ("occlusion", Key::Occlusion),
];

/// What the occlusion flag may be.
const OCCLUSION: Range = Range::closed(0.0, 1.0, "");

impl Key {
    /// The option's name.
    pub fn name(self) -> &'static str {
        KEYS.iter().find(|(_, k)| *k == self).map_or("", |(n, _)| n)
    }

    /// How many numbers the fault has.
    pub fn numbers(self) -> usize {
        match self {
            Key::BaseError => 3,
            Key::Slip => 6,
            _ => 1,
        }
    }

    /// The values the simulator accepts for each number.
    fn range(self) -> Range {
        match self {
            Key::BaseError => bounds::SIM_BASE_ERROR,
            Key::Slip => bounds::SIM_SLIP,
            Key::CameraNoise => bounds::SIM_CAMERA_NOISE,
            Key::Latency => bounds::SIM_LATENCY,
            Key::CameraRate => bounds::SIM_CAMERA_RATE,
            Key::DropRate => bounds::SIM_DROP_RATE,
            Key::LinkLostAt => bounds::SIM_LINK_LOST_AT,
            Key::Occlusion => OCCLUSION,
        }
    }

    /// Sets component `i` of this fault in `f`.
    fn set(self, f: &mut Faults, i: usize, v: f64) {
        match self {
            Key::BaseError => f.base_error[i] = v,
            Key::Slip => f.slip[i] = v,
            Key::CameraNoise => f.camera_noise_px = v,
            Key::Latency => f.camera_latency = v,
            Key::CameraRate => f.camera_rate = v,
            Key::DropRate => f.drop_rate = v,
            Key::LinkLostAt => f.link_lost_at = Some(v),
            Key::Occlusion => f.occlusion = v != 0.0,
        }
    }
}

/// A distribution of one number.
#[derive(Debug, Clone, PartialEq)]
pub enum Dist {
    /// Always this value.
    Fixed(f64),
    /// Uniform on `[a, b]`.
    Uniform(f64, f64),
    /// Normal with this mean and standard deviation, truncated to three standard
    /// deviations (a draw beyond is drawn again), so that every draw is a fault the
    /// simulator accepts.
    Normal(f64, f64),
    /// One of these values, each as likely.
    Choice(Vec<f64>),
}

impl Dist {
    /// The smallest and largest value it draws.
    fn support(&self) -> (f64, f64) {
        match self {
            Dist::Fixed(v) => (*v, *v),
            Dist::Uniform(a, b) => (*a, *b),
            Dist::Normal(m, s) => (m - 3.0 * s, m + 3.0 * s),
            Dist::Choice(v) => v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                    (lo.min(*x), hi.max(*x))
                }),
        }
    }

    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        match self {
            Dist::Fixed(v) => *v,
            Dist::Uniform(a, b) => {
                let u: f64 = rng.random();
                a + (b - a) * u
            }
            Dist::Normal(m, s) => loop {
                // Rejection keeps the shape inside the truncation; 99.7 % of pairs pass.
                let (x, _) = standard_normal_pair(rng);
                if x.abs() <= 3.0 {
                    break m + s * x;
                }
            },
            Dist::Choice(v) => v[rng.random_range(0..v.len())],
        }
    }
}

impl std::fmt::Display for Dist {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Dist::Fixed(v) => write!(f, "{v}"),
            Dist::Uniform(a, b) => write!(f, "uniform({a}, {b})"),
            Dist::Normal(m, s) => write!(f, "normal({m}, {s})"),
            Dist::Choice(v) => {
                let v: Vec<String> = v.iter().map(|x| x.to_string()).collect();
                write!(f, "choice({})", v.join(", "))
            }
        }
    }
}

/// One drawn fault: its key and one distribution per number.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The fault.
    pub key: Key,
    /// One distribution per number of the fault.
    pub dists: Vec<Dist>,
}

/// Which faults a sweep draws and how: parsed from text, printed back the same.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSpace {
    text: String,
    axes: Vec<Axis>,
}

/// One draw of a sweep: its index, the simulator's seed and the drawn numbers, in the
/// order of [`FaultSpace::columns`].
#[derive(Debug, Clone, PartialEq)]
pub struct Draw {
    /// Its index in the sweep (0-based).
    pub index: usize,
    /// The seed of the simulator's noise: with the drawn numbers, `sim(#{ seed, ... })`
    /// runs this draw again in a script.
    pub sim_seed: u64,
    /// The drawn numbers.
    pub values: Vec<f64>,
}

impl FaultSpace {
    /// Parse a fault space: `key = dist; key = [dist, ...]; ...` with `dist` one of a
    /// number, `true`, `false`, `uniform(a, b)`, `normal(mean, sd)`, `choice(v, ...)`. A
    /// single distribution for a fault of several numbers draws each number from it
    /// independently.
    pub fn parse(text: &str) -> Result<FaultSpace> {
        let mut p = Parser {
            text,
            tokens: tokens(text)?,
            at: 0,
        };
        let mut axes: Vec<Axis> = Vec::new();
        loop {
            if p.peek().is_none() {
                break;
            }
            let (name, col) = p.ident()?;
            let key = KEYS
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, k)| *k)
                .ok_or_else(|| {
                    let hint = if name == "seed" {
                        " (each draw gets its own seed, from the sweep's `--seed`)".to_string()
                    } else {
                        format!(
                            "; the faults a sweep draws: {}",
                            KEYS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
                        )
                    };
                    p.error(col, &format!("`{name}` is not a fault a sweep draws{hint}"))
                })?;
            if axes.iter().any(|a| a.key == key) {
                return Err(p.error(col, &format!("`{name}` is drawn twice")));
            }
            p.expect('=')?;
            let start = p.column();
            let dists = if p.eat('[') {
                let mut d = vec![p.dist()?];
                while p.eat(',') {
                    d.push(p.dist()?);
                }
                p.expect(']')?;
                if d.len() != key.numbers() {
                    return Err(p.error(
                        start,
                        &format!(
                            "`{name}` has {} numbers, the list gives {}",
                            key.numbers(),
                            d.len()
                        ),
                    ));
                }
                d
            } else {
                vec![p.dist()?; key.numbers()]
            };
            let range = key.range();
            for (i, d) in dists.iter().enumerate() {
                let (lo, hi) = d.support();
                let what = if key.numbers() > 1 {
                    format!("`{name}[{i}]`")
                } else {
                    format!("`{name}`")
                };
                if !(range.contains(lo) && range.contains(hi)) {
                    return Err(p.error(
                        start,
                        &format!("{what} would be drawn in [{lo}, {hi}], outside {range}"),
                    ));
                }
                if key == Key::Occlusion && !matches!(d, Dist::Fixed(_) | Dist::Choice(_)) {
                    return Err(p.error(
                        start,
                        "`occlusion` is on or off: draw it with `choice(true, false)`",
                    ));
                }
            }
            axes.push(Axis { key, dists });
            if !p.eat(';') {
                if let Some((_, col)) = p.peek() {
                    return Err(p.error(col, "expected `;` between faults"));
                }
                break;
            }
        }
        if axes.is_empty() {
            return Err(Error::Invalid(
                "faults: nothing to draw; write e.g. `base_error = uniform(-0.1, 0.1); camera_noise_px = uniform(0, 1)`".into(),
            ));
        }
        // Written back from what was parsed, so that shards given the same faults with
        // other spacing or number formats are one sweep.
        let text = axes
            .iter()
            .map(|a| {
                let all_same = a.dists.windows(2).all(|w| w[0] == w[1]);
                if a.dists.len() == 1 || all_same {
                    format!("{} = {}", a.key.name(), a.dists[0])
                } else {
                    let d: Vec<String> = a.dists.iter().map(|d| d.to_string()).collect();
                    format!("{} = [{}]", a.key.name(), d.join(", "))
                }
            })
            .collect::<Vec<_>>()
            .join("; ");
        Ok(FaultSpace { text, axes })
    }

    /// Its text, written back from what was parsed: `base_error = [uniform(-0.1, 0.1),
    /// ...]; camera_noise_px = uniform(0, 1)`.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The drawn faults.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// Names of the drawn numbers: `base_error[0]`, ..., `camera_noise_px`.
    pub fn columns(&self) -> Vec<String> {
        let mut out = Vec::new();
        for a in &self.axes {
            let n = a.key.name();
            if a.key.numbers() == 1 {
                out.push(n.to_string());
            } else {
                out.extend((0..a.key.numbers()).map(|i| format!("{n}[{i}]")));
            }
        }
        out
    }

    /// Draw `index` of the sweep seeded `seed`: a function of the two alone, so that any
    /// share of the draws, on any machine and any number of threads, draws the same.
    pub fn draw(&self, seed: u64, index: usize) -> Draw {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(index as u64);
        // Within what a script can write as an integer, so a row can be run again.
        let sim_seed = rng.next_u64() >> 11;
        let values = self
            .axes
            .iter()
            .flat_map(|a| a.dists.iter())
            .map(|d| d.sample(&mut rng))
            .collect();
        Draw {
            index,
            sim_seed,
            values,
        }
    }

    /// `base` with this draw's faults and seed.
    pub fn apply(&self, draw: &Draw, base: &Faults) -> Faults {
        let mut f = base.clone();
        f.seed = draw.sim_seed;
        let mut v = draw.values.iter();
        for a in &self.axes {
            for i in 0..a.key.numbers() {
                if let Some(&x) = v.next() {
                    a.key.set(&mut f, i, x);
                }
            }
        }
        f
    }
}

impl std::fmt::Display for FaultSpace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Num(f64),
    Punct(char),
}

/// Tokens with their 1-based column.
fn tokens(text: &str) -> Result<Vec<(Tok, usize)>> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let col = i + 1;
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_alphabetic() || c == '_' {
            let s = i;
            while i < chars.len() && (chars[i].is_ascii_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            out.push((Tok::Ident(chars[s..i].iter().collect()), col));
        } else if c.is_ascii_digit() || c == '.' || c == '-' || c == '+' {
            let s = i;
            i += 1;
            while i < chars.len()
                && (chars[i].is_ascii_digit()
                    || chars[i] == '.'
                    || chars[i] == 'e'
                    || chars[i] == 'E'
                    || ((chars[i] == '-' || chars[i] == '+') && matches!(chars[i - 1], 'e' | 'E')))
            {
                i += 1;
            }
            let s: String = chars[s..i].iter().collect();
            let v: f64 = s.parse().map_err(|_| {
                Error::Invalid(format!("faults, column {col}: `{s}` is not a number"))
            })?;
            if !v.is_finite() {
                return Err(Error::Invalid(format!(
                    "faults, column {col}: `{s}` is not a finite number"
                )));
            }
            out.push((Tok::Num(v), col));
        } else if "=;,()[]".contains(c) {
            out.push((Tok::Punct(c), col));
            i += 1;
        } else {
            return Err(Error::Invalid(format!(
                "faults, column {col}: unexpected `{c}`"
            )));
        }
    }
    Ok(out)
}

struct Parser<'a> {
    text: &'a str,
    tokens: Vec<(Tok, usize)>,
    at: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<(Tok, usize)> {
        self.tokens.get(self.at).cloned()
    }

    fn column(&self) -> usize {
        self.peek()
            .map_or(self.text.chars().count() + 1, |(_, c)| c)
    }

    fn error(&self, col: usize, what: &str) -> Error {
        Error::Invalid(format!("faults, column {col}: {what}"))
    }

    fn eat(&mut self, c: char) -> bool {
        if matches!(self.peek(), Some((Tok::Punct(p), _)) if p == c) {
            self.at += 1;
            true
        } else {
            false
        }
    }

    fn expect(&mut self, c: char) -> Result<()> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(self.error(self.column(), &format!("expected `{c}`")))
        }
    }

    fn ident(&mut self) -> Result<(String, usize)> {
        match self.peek() {
            Some((Tok::Ident(s), c)) => {
                self.at += 1;
                Ok((s, c))
            }
            _ => Err(self.error(self.column(), "expected the name of a fault")),
        }
    }

    fn number(&mut self) -> Result<f64> {
        match self.peek() {
            Some((Tok::Num(v), _)) => {
                self.at += 1;
                Ok(v)
            }
            Some((Tok::Ident(s), _)) if s == "true" || s == "false" => {
                self.at += 1;
                Ok(if s == "true" { 1.0 } else { 0.0 })
            }
            _ => Err(self.error(self.column(), "expected a number")),
        }
    }

    fn dist(&mut self) -> Result<Dist> {
        let col = self.column();
        let name = match self.peek() {
            Some((Tok::Ident(s), _)) if s != "true" && s != "false" => {
                self.at += 1;
                s
            }
            _ => return Ok(Dist::Fixed(self.number()?)),
        };
        self.expect('(')?;
        let mut args = vec![self.number()?];
        while self.eat(',') {
            args.push(self.number()?);
        }
        self.expect(')')?;
        let two = |what: &str| -> Result<(f64, f64)> {
            match args[..] {
                [a, b] => Ok((a, b)),
                _ => Err(self.error(
                    col,
                    &format!("`{name}` takes two numbers ({what}), got {}", args.len()),
                )),
            }
        };
        match name.as_str() {
            "uniform" => {
                let (a, b) = two("the smallest and the largest value")?;
                if a > b {
                    return Err(self.error(col, &format!("uniform({a}, {b}): {a} > {b}")));
                }
                Ok(Dist::Uniform(a, b))
            }
            "normal" => {
                let (m, s) = two("the mean and the standard deviation")?;
                if s < 0.0 {
                    return Err(self.error(
                        col,
                        &format!("normal({m}, {s}): a standard deviation is not negative"),
                    ));
                }
                Ok(Dist::Normal(m, s))
            }
            "choice" => Ok(Dist::Choice(args)),
            other => Err(self.error(
                col,
                &format!(
                    "`{other}` is not a distribution; use uniform(a, b), normal(mean, sd) or choice(v, ...)"
                ),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_space_parses_and_draws_inside_its_supports() {
        let s = FaultSpace::parse(
            "base_error = [uniform(-0.1, 0.1), uniform(-0.1, 0.1), normal(0, 0.01)]; camera_noise_px = uniform(0, 1); occlusion = choice(true, false); latency = 0.03;",
        )
        .unwrap();
        assert_eq!(
            s.columns(),
            [
                "base_error[0]",
                "base_error[1]",
                "base_error[2]",
                "camera_noise_px",
                "occlusion",
                "latency"
            ]
        );
        let mut seen = [false; 2];
        let mut sum = 0.0;
        for k in 0..2000 {
            let d = s.draw(7, k);
            assert!(d.values[0].abs() <= 0.1 && d.values[1].abs() <= 0.1);
            assert!(d.values[2].abs() <= 0.03);
            assert!((0.0..=1.0).contains(&d.values[3]));
            seen[d.values[4] as usize] = true;
            assert_eq!(d.values[5], 0.03);
            sum += d.values[0];
            let f = s.apply(&d, &Faults::default());
            assert_eq!(f.base_error[2], d.values[2]);
            assert_eq!(f.occlusion, d.values[4] == 1.0);
            assert_eq!(f.seed, d.sim_seed);
            assert!(f.validate().is_ok());
        }
        assert!(seen[0] && seen[1]);
        // The mean of 2000 uniform draws on [-0.1, 0.1]: σ of the mean 0.058/√2000 = 0.0013.
        assert!((sum / 2000.0).abs() < 0.0052, "mean {}", sum / 2000.0);
    }

    #[test]
    fn the_same_faults_written_otherwise_are_the_same_space() {
        let a = FaultSpace::parse(
            "base_error=[uniform(-0.1,0.1),uniform(-1e-1, 0.10),0.0];latency = 0.030",
        )
        .unwrap();
        let b = FaultSpace::parse(
            " base_error = [uniform(-0.1, 0.1), uniform(-0.1, 0.1), 0]; latency = 3e-2 ;",
        )
        .unwrap();
        assert_eq!(a.text(), b.text());
        assert_eq!(
            a.text(),
            "base_error = [uniform(-0.1, 0.1), uniform(-0.1, 0.1), 0]; latency = 0.03"
        );
        assert_eq!(FaultSpace::parse(a.text()).unwrap(), a);
        assert_eq!(
            FaultSpace::parse("slip = uniform(0, 0.01)").unwrap().text(),
            "slip = uniform(0, 0.01)"
        );
    }

    #[test]
    fn a_draw_depends_on_the_seed_and_its_index_only() {
        let s = FaultSpace::parse("drop_rate = uniform(0, 0.3)").unwrap();
        assert_eq!(s.draw(3, 41), s.draw(3, 41));
        assert_ne!(s.draw(3, 41).values, s.draw(3, 42).values);
        assert_ne!(s.draw(3, 41).values, s.draw(4, 41).values);
        assert!(s.draw(3, 41).sim_seed < 1 << 53);
        // A single distribution on a fault of three numbers draws each on its own.
        let b = FaultSpace::parse("base_error = uniform(-0.1, 0.1)").unwrap();
        let d = b.draw(1, 0);
        assert_eq!(d.values.len(), 3);
        assert!(d.values[0] != d.values[1] && d.values[1] != d.values[2]);
    }

    #[test]
    fn bad_spaces_are_refused_naming_the_column() {
        let err = |t: &str| FaultSpace::parse(t).unwrap_err().to_string();
        assert!(err("base_eror = 1").contains("column 1: `base_eror` is not a fault"));
        assert!(err("seed = 3").contains("its own seed"));
        assert!(err("drop_rate = uniform(0, 2)").contains("outside [0, 1]"));
        assert!(err("latency = uniform(0.1, 0.0)").contains("0.1 > 0"));
        assert!(err("latency = normal(0.0, 0.01)").contains("[-0.03, 0.03]"));
        assert!(err("base_error = [0, 0]").contains("has 3 numbers, the list gives 2"));
        assert!(err("latency = 0.1 drop_rate = 0").contains("column 15: expected `;`"));
        assert!(err("latency = gauss(0, 1)").contains("`gauss` is not a distribution"));
        assert!(err("latency = uniform(0)").contains("takes two numbers"));
        assert!(err("occlusion = uniform(0, 1)").contains("choice(true, false)"));
        assert!(err("latency = 0; latency = 1").contains("drawn twice"));
        assert!(err("").contains("nothing to draw"));
        assert!(err("latency = 1e999").contains("not a finite number"));
        assert!(err("latency = $").contains("unexpected `$`"));
    }
}
