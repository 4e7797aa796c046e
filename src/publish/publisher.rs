//! The daemon's side: creates the services and publishes on them.

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use l3gd20d_client::error::IpcContext;

use super::PublishError;
use super::control::{ControlRequest, ControlResponse};
use super::message::{ControlRequestV1, ControlResponseV2, HeadingV1, StatusV2, wrap_rad};
use super::services::{
    HEADING_HISTORY, HEADING_SUBSCRIBER_BUFFER, MAX_CONTROL_CLIENTS, MAX_NODES, MAX_SUBSCRIBERS,
    PublishSettings, STATUS_SUBSCRIBER_BUFFER, ServiceNames,
};
use crate::sample::{HeadingOutput, wrap_deg};

/// Converts a pipeline output (degrees) into the wire form (radians).
pub fn heading_v1(out: &HeadingOutput, timestamp_ns: u64, sequence: u64) -> HeadingV1 {
    HeadingV1 {
        timestamp_ns,
        sequence,
        heading_rad: wrap_rad(wrap_deg(out.heading_deg).to_radians()),
        heading_unwrapped_rad: out.heading_deg.to_radians(),
        yaw_rate_rad_s: out.yaw_rate_dps.to_radians(),
        heading_std_rad: out.heading_std_deg.to_radians(),
        bias_rad_s: out.bias_dps.to_radians() as f32,
        temperature_c: out.temperature_c as f32,
        motion_state: out.motion_state as u32,
        flags: out.flags.bits(),
    }
}

type PubSubService<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;
type ControlService = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    ControlRequestV1,
    (),
    ControlResponseV2,
    (),
>;

/// Publishes the heading, its wake-up event and the status, and serves
/// control requests. iceoryx2 `ipc` ports are not `Send`: create it inside the
/// thread that uses it. Nothing here blocks on a subscriber: a subscriber
/// whose buffer is full loses its oldest sample (and sees a sequence gap).
pub struct Publisher {
    names: ServiceNames,
    _heading_service: PubSubService<HeadingV1>,
    heading: iceoryx2::port::publisher::Publisher<ipc::Service, HeadingV1, ()>,
    _event_service: EventService,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    _status_service: PubSubService<StatusV2>,
    status: iceoryx2::port::publisher::Publisher<ipc::Service, StatusV2, ()>,
    _control_service: ControlService,
    server:
        iceoryx2::port::server::Server<ipc::Service, ControlRequestV1, (), ControlResponseV2, ()>,
    next_sequence: u64,
    last_status: StatusV2,
    stale_nodes_removed: u64,
    // Declared last: the ports and services above are dropped before it.
    _node: Node<ipc::Service>,
}

impl Publisher {
    /// Creates (or opens, after an unclean stop) every service of
    /// `settings.service_prefix`, after removing what dead nodes (a daemon
    /// killed with SIGKILL) left behind.
    pub fn new(settings: &PublishSettings) -> Result<Publisher, PublishError> {
        let names = settings.names()?;
        let node = settings.node("l3gd20d")?;
        let cleanup = node.try_cleanup_dead_nodes();
        if cleanup.failed_cleanups > 0 {
            tracing::warn!(
                failed = cleanup.failed_cleanups,
                "could not remove the stale iceoryx2 resources of some dead nodes"
            );
        }

        let heading_service = node
            .service_builder(&names.heading)
            .publish_subscribe::<HeadingV1>()
            .history_size(HEADING_HISTORY)
            .subscriber_max_buffer_size(HEADING_SUBSCRIBER_BUFFER)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_publishers(1)
            .max_nodes(MAX_NODES)
            .enable_safe_overflow(true)
            .open_or_create()
            .ipc(|| service_error("publish-subscribe", &names.heading))?;
        let heading = heading_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .ipc(|| {
                format!(
                    "cannot create the publisher of {} (is another daemon running with this prefix?)",
                    names.heading.as_str()
                )
            })?;

        let event_service = node
            .service_builder(&names.heading)
            .event()
            .max_listeners(MAX_SUBSCRIBERS)
            .max_notifiers(2)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .ipc(|| service_error("event", &names.heading))?;
        let notifier = event_service
            .notifier_builder()
            .create()
            .ipc(|| format!("cannot create the notifier of {}", names.heading.as_str()))?;

        let status_service = node
            .service_builder(&names.status)
            .publish_subscribe::<StatusV2>()
            .history_size(1)
            .subscriber_max_buffer_size(STATUS_SUBSCRIBER_BUFFER)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_publishers(1)
            .max_nodes(MAX_NODES)
            .enable_safe_overflow(true)
            .open_or_create()
            .ipc(|| service_error("publish-subscribe", &names.status))?;
        let status = status_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .ipc(|| format!("cannot create the publisher of {}", names.status.as_str()))?;

        let control_service = node
            .service_builder(&names.control)
            .request_response::<ControlRequestV1, ControlResponseV2>()
            .max_servers(1)
            .max_clients(MAX_CONTROL_CLIENTS)
            .max_nodes(MAX_NODES)
            .enable_safe_overflow_for_requests(true)
            .enable_safe_overflow_for_responses(true)
            .open_or_create()
            .ipc(|| service_error("request-response", &names.control))?;
        let server = control_service
            .server_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .ipc(|| format!("cannot create the server of {}", names.control.as_str()))?;

        Ok(Publisher {
            names,
            _heading_service: heading_service,
            heading,
            _event_service: event_service,
            notifier,
            _status_service: status_service,
            status,
            _control_service: control_service,
            server,
            next_sequence: 0,
            last_status: StatusV2::default(),
            stale_nodes_removed: cleanup.cleanups,
            _node: node,
        })
    }

    /// Publishes one heading sample and returns its sequence number. The
    /// sequence advances even when sending fails, so subscribers see the loss
    /// as a gap. Subscribers are woken by [`Publisher::notify`], once per batch.
    pub fn publish(&mut self, out: &HeadingOutput, timestamp_ns: u64) -> Result<u64, PublishError> {
        let sequence = self.next_sequence;
        self.next_sequence += 1;
        let sample = self
            .heading
            .loan_uninit()
            .ipc(|| format!("cannot loan a sample on {}", self.names.heading.as_str()))?;
        sample
            .write_payload(heading_v1(out, timestamp_ns, sequence))
            .send()
            .ipc(|| format!("cannot send on {}", self.names.heading.as_str()))?;
        Ok(sequence)
    }

    /// Wakes the subscribers waiting on the `{prefix}/heading` event.
    pub fn notify(&self) -> Result<(), PublishError> {
        self.notifier
            .notify()
            .ipc(|| format!("cannot notify on {}", self.names.heading.as_str()))?;
        Ok(())
    }

    /// Publishes the status (also kept as the answer to undecodable requests).
    pub fn publish_status(&mut self, status: &StatusV2) -> Result<(), PublishError> {
        self.last_status = *status;
        self.status
            .send_copy(*status)
            .ipc(|| format!("cannot send on {}", self.names.status.as_str()))?;
        Ok(())
    }

    /// Answers every pending control request without blocking, through
    /// `handler`; requests that do not decode are answered with their error
    /// code and the last published status. Also connects new subscribers, so
    /// a late joiner gets the history sample even while nothing is published.
    /// Returns the number of requests answered.
    pub fn poll_control(
        &mut self,
        mut handler: impl FnMut(ControlRequest) -> ControlResponse,
    ) -> Result<usize, PublishError> {
        let _ = self.heading.update_connections();
        let _ = self.status.update_connections();
        let mut answered = 0;
        while let Some(active) = self
            .server
            .receive()
            .ipc(|| format!("cannot receive on {}", self.names.control.as_str()))?
        {
            let response = match ControlRequest::from_wire(active.payload()) {
                Ok(request) => handler(request),
                Err(code) => ControlResponse::error(code, self.last_status),
            };
            // A client that went away is not the daemon's failure.
            if let Err(e) = active.send_copy(response.to_wire()) {
                tracing::debug!("control response not delivered: {e:?}");
            }
            answered += 1;
        }
        Ok(answered)
    }

    /// The sequence number the next published heading will carry.
    pub fn next_sequence(&self) -> u64 {
        self.next_sequence
    }

    /// Dead nodes whose resources were removed at start.
    pub fn stale_nodes_removed(&self) -> u64 {
        self.stale_nodes_removed
    }
}

fn service_error(pattern: &str, name: &ServiceName) -> String {
    format!(
        "cannot create or open the {pattern} service {} (one left with other settings, \
         e.g. created by a client, must be removed first)",
        name.as_str()
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::{Flags, MotionState};
    use std::f64::consts::PI;

    #[test]
    fn heading_from_output_converts_degrees_to_radians() {
        let out = HeadingOutput {
            t_s: 1.5,
            heading_deg: 450.0,
            yaw_rate_dps: -90.0,
            bias_dps: 0.5,
            heading_std_deg: 2.0,
            temperature_c: 3.25,
            vibration: 0.1,
            motion_state: MotionState::Turning,
            flags: Flags::GAP | Flags::HDE_APPLIED,
        };
        let h = heading_v1(&out, 123, 7);
        assert_eq!(h.timestamp_ns, 123);
        assert_eq!(h.sequence, 7);
        assert!((h.heading_rad - PI / 2.0).abs() < 1e-12);
        assert!((h.heading_unwrapped_rad - 2.5 * PI).abs() < 1e-12);
        assert!((h.yaw_rate_rad_s + PI / 2.0).abs() < 1e-12);
        assert!((h.heading_std_rad - 2.0f64.to_radians()).abs() < 1e-15);
        assert!((h.bias_rad_s - 0.5f64.to_radians() as f32).abs() < 1e-9);
        assert_eq!(h.temperature_c, 3.25);
        assert_eq!(h.motion_state, 3);
        assert_eq!(h.motion(), Some(MotionState::Turning));
        assert_eq!(h.flags, (Flags::GAP | Flags::HDE_APPLIED).bits());
    }

    #[test]
    fn wrapped_heading_stays_in_half_open_interval() {
        for deg in [
            -180.0,
            180.0,
            179.999_999_999_999_97,
            -179.999_999_999_999_97,
            -540.0,
            1e9 + 0.5,
            -1e-300,
        ] {
            let out = HeadingOutput {
                heading_deg: deg,
                ..Default::default()
            };
            let h = heading_v1(&out, 0, 0);
            assert!(
                (-PI..PI).contains(&h.heading_rad),
                "{deg} -> {}",
                h.heading_rad
            );
        }
        assert_eq!(wrap_rad(PI), -PI);
        assert_eq!(wrap_rad(-PI), -PI);
        assert!((wrap_rad(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
    }
}
