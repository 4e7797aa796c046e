//! The control plane on `{prefix}/control`: typed requests and responses over
//! the plain wire structs, and a small client (used by tests and tools).

use std::time::{Duration, Instant};

use super::error::{Error, IpcContext};
use iceoryx2::prelude::*;

use super::message::{ControlCode, ControlRequestV1, ControlResponseV2, StatusV2, request_kind};
use super::services::PublishSettings;

/// Largest |heading| a set-heading request may carry, radians (about
/// 160 000 turns); beyond it, or not finite, it is refused with
/// [`ControlCode::InvalidArgument`] (`1e308` is finite, but not a heading).
pub const MAX_SET_HEADING_RAD: f64 = 1e6;

/// What a client asks the daemon.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControlRequest {
    /// Set the current heading (radians, counter-clockwise positive).
    SetHeading { heading_rad: f64 },
    /// Restart the start-up calibration; the robot must stand still.
    Recalibrate,
    /// Just return the status.
    GetStatus,
}

impl ControlRequest {
    pub fn to_wire(self) -> ControlRequestV1 {
        let (kind, arg) = match self {
            ControlRequest::SetHeading { heading_rad } => (request_kind::SET_HEADING, heading_rad),
            ControlRequest::Recalibrate => (request_kind::RECALIBRATE, 0.0),
            ControlRequest::GetStatus => (request_kind::GET_STATUS, 0.0),
        };
        ControlRequestV1 {
            kind,
            reserved: 0,
            arg,
        }
    }

    /// Decodes a request from any client; what cannot be served is the code to
    /// answer with.
    pub fn from_wire(w: &ControlRequestV1) -> Result<Self, ControlCode> {
        match w.kind {
            request_kind::SET_HEADING
                if w.arg.is_finite() && w.arg.abs() <= MAX_SET_HEADING_RAD =>
            {
                Ok(ControlRequest::SetHeading { heading_rad: w.arg })
            }
            request_kind::SET_HEADING => Err(ControlCode::InvalidArgument),
            request_kind::RECALIBRATE => Ok(ControlRequest::Recalibrate),
            request_kind::GET_STATUS => Ok(ControlRequest::GetStatus),
            _ => Err(ControlCode::UnknownRequest),
        }
    }
}

/// The daemon's answer: a code and its status after handling the request.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlResponse {
    pub code: ControlCode,
    pub status: StatusV2,
}

impl ControlResponse {
    pub fn ok(status: StatusV2) -> Self {
        ControlResponse {
            code: ControlCode::Ok,
            status,
        }
    }

    pub fn error(code: ControlCode, status: StatusV2) -> Self {
        ControlResponse { code, status }
    }

    pub fn to_wire(self) -> ControlResponseV2 {
        ControlResponseV2 {
            code: self.code as u32,
            reserved: 0,
            status: self.status,
        }
    }

    /// An unknown code from a newer daemon reads as `Internal`.
    pub fn from_wire(w: &ControlResponseV2) -> Self {
        ControlResponse {
            code: ControlCode::from_u32(w.code).unwrap_or(ControlCode::Internal),
            status: w.status,
        }
    }
}

type ControlService = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    ControlRequestV1,
    (),
    ControlResponseV2,
    (),
>;

/// A control client: opens `{prefix}/control` (never creates it).
pub struct ControlClient {
    _node: Node<ipc::Service>,
    _service: ControlService,
    client:
        iceoryx2::port::client::Client<ipc::Service, ControlRequestV1, (), ControlResponseV2, ()>,
}

impl ControlClient {
    pub fn open(settings: &PublishSettings) -> Result<Self, Error> {
        let names = settings.names()?;
        let node = settings.node("l3gd20d-control")?;
        let service = node
            .service_builder(&names.control)
            .request_response::<ControlRequestV1, ControlResponseV2>()
            .open()
            .ipc(|| format!("cannot open {}", names.control.as_str()))?;
        let client = service
            .client_builder()
            .create()
            .ipc(|| format!("cannot create a client on {}", names.control.as_str()))?;
        Ok(ControlClient {
            _node: node,
            _service: service,
            client,
        })
    }

    /// Sends one request and waits up to `timeout` for the answer (polling:
    /// the daemon answers from its correction loop, within a batch period).
    pub fn request(
        &self,
        request: ControlRequest,
        timeout: Duration,
    ) -> Result<ControlResponse, Error> {
        let response = self.request_wire(request.to_wire(), timeout)?;
        Ok(ControlResponse::from_wire(&response))
    }

    /// Like [`ControlClient::request`] with the raw wire structs (any `kind`).
    pub fn request_wire(
        &self,
        request: ControlRequestV1,
        timeout: Duration,
    ) -> Result<ControlResponseV2, Error> {
        let pending = self
            .client
            .send_copy(request)
            .ipc(|| "cannot send the control request".to_string())?;
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(response) = pending
                .receive()
                .ipc(|| "cannot receive the control response".to_string())?
            {
                return Ok(*response.payload());
            }
            if Instant::now() >= deadline {
                return Err(Error::NoResponse(timeout));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_round_trip_through_the_wire_form() {
        for r in [
            ControlRequest::SetHeading { heading_rad: -1.25 },
            ControlRequest::Recalibrate,
            ControlRequest::GetStatus,
        ] {
            assert_eq!(ControlRequest::from_wire(&r.to_wire()), Ok(r));
        }
    }

    #[test]
    fn unknown_kind_and_non_finite_heading_are_refused_with_a_code() {
        let w = ControlRequestV1 {
            kind: 77,
            reserved: 0,
            arg: 0.0,
        };
        assert_eq!(
            ControlRequest::from_wire(&w),
            Err(ControlCode::UnknownRequest)
        );
        for arg in [f64::NAN, f64::INFINITY, 1e308, -1e7] {
            let w = ControlRequestV1 {
                kind: request_kind::SET_HEADING,
                reserved: 0,
                arg,
            };
            assert_eq!(
                ControlRequest::from_wire(&w),
                Err(ControlCode::InvalidArgument),
                "{arg}"
            );
        }
    }

    #[test]
    fn responses_round_trip_and_unknown_codes_read_as_internal() {
        let status = StatusV2 {
            samples: 42,
            ..Default::default()
        };
        let r = ControlResponse::error(ControlCode::Rejected, status);
        assert_eq!(ControlResponse::from_wire(&r.to_wire()), r);
        let mut w = r.to_wire();
        w.code = 1000;
        assert_eq!(ControlResponse::from_wire(&w).code, ControlCode::Internal);
    }
}
