//! iceoryx2 services (DESIGN.md section 4): `{prefix}/heading` pub/sub + event,
//! `{prefix}/status`, `{prefix}/control`, and the `l3gd20d::HeadingV1` payload.

pub mod echo;
