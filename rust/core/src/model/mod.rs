//! Robot and object descriptions: MJCF and URDF reading, the Adroit hand, the UR5 + Allegro arm,
//! YCB objects and stand-ins, kinematic Jacobians and IK.

pub mod adroit;
pub mod hand;
pub mod ik;
pub mod jacobian;
pub mod mjcf;
pub mod objects;
pub mod robot;
pub mod ur5_allegro;
pub mod urdf;
pub mod urdf_export;
