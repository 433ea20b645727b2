//! Robot and object descriptions: MJCF reading, the Adroit hand, YCB objects and stand-ins.

pub mod adroit;
pub mod hand;
pub mod ik;
pub mod mjcf;
pub mod objects;
pub mod robot;
pub mod ur5_allegro;
pub mod urdf;
