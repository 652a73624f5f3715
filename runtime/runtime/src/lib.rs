//! sm-runtime: moves SpatialMind messages between stage processes over iceoryx2 shared
//! memory and hosts stages (`Stage` + `stage_main`). Stage authors never touch iceoryx2.

pub mod answers;
pub mod bench;
pub mod error;
pub mod events;
pub mod held;
pub mod iox;
pub mod pubsub;
pub mod signal;
pub mod stats;
pub mod wire;

pub use error::{is_stop, TransportError};
pub use events::{Event, Events};
pub use held::Held;
pub use iox::{
    list_prefix_files, remove_prefix_files, remove_stale_nodes, shm_usage, StaleCleanup, Transport,
};
pub use pubsub::{
    linger, recv_any, InputPort, OutputOptions, OutputPort, OutputStream, Received, Recv,
};
pub use stats::{Meter, NodeStats, PortStats};
pub mod frame_store;
pub mod params;
pub mod reqres;
pub mod stage;

pub use frame_store::{FrameStoreReader, FrameStoreWriter};
pub use params::{decode_params, ParamsError};
pub use reqres::{ClientPort, Request, Response, ServerExtras, ServerPort};
pub use stage::{
    entry, init_tracing, read_node_config, stage_main, PortOptions, Stage, StageContext, StageEntry,
};
pub mod test_stages;

pub use test_stages::TEST_DESCRIPTORS;
