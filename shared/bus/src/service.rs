//! Opening a block's publish-subscribe service and the event service beside it, with the
//! block's QoS and the layout-hash check.

use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::port_factory::{event, publish_subscribe};
use knead_blocks::Block;

use crate::error::OpenError;
use crate::node::{BusNode, service_name};

/// Service attribute carrying the block layout hash.
pub const LAYOUT_HASH_KEY: &str = "knead.layout_hash";

/// Both halves of one block service.
pub(crate) struct BlockService<B: Block> {
    pub(crate) name: String,
    pub(crate) data: publish_subscribe::PortFactory<ipc::Service, B, ()>,
    pub(crate) event: event::PortFactory<ipc::Service>,
}

pub(crate) fn layout_hash_text<B: Block>() -> String {
    format!("{:016x}", B::info().layout_hash())
}

/// Layout hash stored on an existing service, if the service exists.
pub(crate) fn existing_layout_hash(
    node: &BusNode,
    name: &ServiceName,
) -> Result<Option<String>, OpenError> {
    let details = ipc::Service::details(name, &node.config, MessagingPattern::PublishSubscribe)
        .map_err(|e| OpenError::Service {
            service: name.to_string(),
            detail: format!("{e:?}"),
        })?;
    let Some(details) = details else {
        return Ok(None);
    };
    let key = AttributeKey::new(LAYOUT_HASH_KEY.as_bytes()).expect("valid attribute key");
    let value = details
        .static_details
        .attributes()
        .key_value(&key, 0)
        .map(|v| v.to_string())
        .unwrap_or_else(|| "none".to_string());
    Ok(Some(value))
}

/// Applies `B::QOS` to a publish-subscribe service builder (also used by benchmarks that
/// compare against bare iceoryx2 ports configured the same way).
pub fn with_qos<B: Block>(
    builder: iceoryx2::service::builder::publish_subscribe::Builder<B, (), ipc::Service>,
) -> iceoryx2::service::builder::publish_subscribe::Builder<B, (), ipc::Service> {
    let qos = B::QOS;
    builder
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .subscriber_max_buffer_size(qos.buffer)
        .history_size(qos.history)
        .enable_safe_overflow(qos.safe_overflow)
}

impl<B: Block> BlockService<B> {
    /// Opens `knead/<service>` (normally `B::SERVICE`) for block type `B`.
    pub(crate) fn open(node: &BusNode, service: &str) -> Result<Self, OpenError> {
        let name = service_name(service);
        let service_name =
            ServiceName::new(&name).map_err(|_| OpenError::InvalidName(name.clone()))?;
        let ours = layout_hash_text::<B>();
        if let Some(theirs) = existing_layout_hash(node, &service_name)?
            && theirs != ours
        {
            return Err(OpenError::LayoutMismatch {
                service: name,
                block: B::info().name,
                ours,
                theirs,
            });
        }
        let key = AttributeKey::new(LAYOUT_HASH_KEY.as_bytes()).expect("valid attribute key");
        let value = AttributeValue::new(ours.as_bytes()).expect("hash fits an attribute value");
        let verifier = AttributeVerifier::new()
            .require(&key, &value)
            .expect("one attribute fits");
        let data = with_qos(
            node.node
                .service_builder(&service_name)
                .publish_subscribe::<B>(),
        )
        .open_or_create_with_attributes(&verifier)
        .map_err(|e| match existing_layout_hash(node, &service_name) {
            Ok(Some(theirs)) if theirs != ours => OpenError::LayoutMismatch {
                service: name.clone(),
                block: B::info().name,
                ours: ours.clone(),
                theirs,
            },
            _ => OpenError::Service {
                service: name.clone(),
                detail: format!("{e:?}"),
            },
        })?;
        let event = node
            .node
            .service_builder(&service_name)
            .event()
            .max_listeners(B::QOS.max_subscribers + 2)
            .max_notifiers(B::QOS.max_publishers + 2)
            .open_or_create()
            .map_err(|e| OpenError::Event {
                service: name.clone(),
                detail: format!("{e:?}"),
            })?;
        Ok(BlockService { name, data, event })
    }
}
