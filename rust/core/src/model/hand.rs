//! Which robot a task or a simulator uses (`hand="adroit" | "allegro"`) and the parts that differ
//! between them: model, simulation settings, tracked bodies, object material.

use super::objects::ObjectSpec;
use super::robot::Robot;
use super::{adroit, ur5_allegro};
use crate::error::{Result, VividexError};
use crate::sim::SimConfig;
use std::path::Path;

/// Object density (kg/m^3) and friction of the SAPIEN version's scene. Spec section 6 ([SP]).
pub const SAPIEN_OBJECT_MATERIAL: (f64, f64) = (1000.0, 1.5);

/// The robot of a task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Hand {
    /// The free-floating Adroit hand of the MuJoCo version ([MJ]).
    #[default]
    Adroit,
    /// The Allegro hand on a UR5 arm of the SAPIEN version ([SP]).
    Allegro,
}

impl Hand {
    /// Accepted names.
    pub const NAMES: [&'static str; 3] = ["adroit", "allegro", "ur5_allegro"];

    /// Parses `"adroit"` or `"allegro"` (alias `"ur5_allegro"`).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "adroit" => Ok(Hand::Adroit),
            "allegro" | "ur5_allegro" => Ok(Hand::Allegro),
            other => Err(VividexError::unknown("hand", other, &Self::NAMES)),
        }
    }

    /// The user-facing name.
    pub fn name(&self) -> &'static str {
        match self {
            Hand::Adroit => "adroit",
            Hand::Allegro => "allegro",
        }
    }

    /// Loads the robot (Adroit: upstream copy from the data dir, else gymnasium-robotics' XML).
    pub fn load_robot(&self, data_dir: Option<&Path>, gym_adroit_xml: Option<&Path>) -> Result<Robot> {
        match self {
            Hand::Adroit => match (data_dir, gym_adroit_xml) {
                (Some(d), _) => adroit::load_upstream(d),
                (None, Some(x)) => adroit::load_from_gymnasium_robotics(x),
                (None, None) => Err(VividexError::Value(
                    "no Adroit model: pass a data directory (VIVIDEX_DATA) or install gymnasium-robotics".into(),
                )),
            },
            Hand::Allegro => ur5_allegro::load(data_dir),
        }
    }

    /// Default simulation settings (Adroit: [MJ] 2.5 ms x 10; Allegro: [SP] 5 ms x 10 and its table).
    pub fn sim_config(&self) -> SimConfig {
        match self {
            Hand::Adroit => SimConfig::default(),
            Hand::Allegro => SimConfig::sapien(),
        }
    }

    /// The palm body (end effector).
    pub fn palm_body(&self) -> &'static str {
        match self {
            Hand::Adroit => "palm",
            Hand::Allegro => ur5_allegro::PALM_BODY,
        }
    }

    /// Fingertip bodies, thumb first.
    pub fn fingertip_bodies(&self) -> &'static [&'static str] {
        match self {
            Hand::Adroit => &adroit::FINGERTIP_BODIES,
            Hand::Allegro => &ur5_allegro::FINGERTIP_BODIES,
        }
    }

    /// Applies the hand's scene material to an object (Allegro: SAPIEN density and friction).
    pub fn adapt_object(&self, spec: &mut ObjectSpec) {
        if let Hand::Allegro = self {
            let (density, friction) = SAPIEN_OBJECT_MATERIAL;
            if spec.piece_masses.is_none() {
                spec.density = density;
            }
            spec.friction = friction;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_and_unknown_names_list_the_known_ones() {
        assert_eq!(Hand::parse("adroit").unwrap(), Hand::Adroit);
        assert_eq!(Hand::parse("allegro").unwrap(), Hand::Allegro);
        assert_eq!(Hand::parse("ur5_allegro").unwrap(), Hand::Allegro);
        let e = Hand::parse("shadow").unwrap_err().to_string();
        assert!(e.contains("shadow") && e.contains("allegro"), "{e}");
        assert_eq!(Hand::Allegro.sim_config().timestep, 0.005);
        assert_eq!(Hand::Adroit.sim_config().timestep, 0.0025);
    }

    #[test]
    fn allegro_without_data_says_the_data_dir_is_needed() {
        let e = Hand::Allegro.load_robot(None, None).unwrap_err();
        assert!(matches!(e, VividexError::Io { .. }));
        assert!(e.to_string().contains("data directory"), "{e}");
    }
}
