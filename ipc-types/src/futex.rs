//! A service variant whose event is a semaphore in shared memory (a futex) instead of
//! iceoryx2's default Unix datagram socket.
//!
//! Waking a listener then costs a `futex` call instead of a socket send, and its wait no
//! `epoll`, `recvfrom` and `fcntl`. The price: the listener has no file descriptor, so it
//! cannot sit in a WaitSet, and in iceoryx2 0.10 its timed wait is a busy one (up to 10,000
//! `sched_yield`s, then short sleeps); only its blocking wait sleeps in the kernel. The swarm's
//! processes need timed waits (the world's tick, the robots' deadlines), so they keep the
//! default [`Transport`](crate::Transport); the bare relay of the transport floor uses this
//! variant to measure the fastest wake-up iceoryx2 offers.

use core::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::ipc;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_cal::arc_sync_policy::single_threaded::SingleThreaded;
use iceoryx2_cal::event::SemaphoreShmCountingBitSet;

/// `ipc::Service` with the semaphore event.
#[derive(Debug, Clone)]
pub struct FutexTransport {}

impl iceoryx2::service::Service for FutexTransport {
    type StaticStorage = <ipc::Service as iceoryx2::service::Service>::StaticStorage;
    type ConfigSerializer = <ipc::Service as iceoryx2::service::Service>::ConfigSerializer;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        <ipc::Service as iceoryx2::service::Service>::PersistentDynamicStorage<T>;
    type Bag = <ipc::Service as iceoryx2::service::Service>::Bag;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        <ipc::Service as iceoryx2::service::Service>::DynamicStorage<T>;
    type ServiceNameHasher = <ipc::Service as iceoryx2::service::Service>::ServiceNameHasher;
    type SharedMemory = <ipc::Service as iceoryx2::service::Service>::SharedMemory;
    type ResizableSharedMemory =
        <ipc::Service as iceoryx2::service::Service>::ResizableSharedMemory;
    type Connection = <ipc::Service as iceoryx2::service::Service>::Connection;
    type Event = SemaphoreShmCountingBitSet;
    type Monitoring = <ipc::Service as iceoryx2::service::Service>::Monitoring;
    type Reactor = <ipc::Service as iceoryx2::service::Service>::Reactor;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        <ipc::Service as iceoryx2::service::Service>::BlackboardMgmt<KeyType>;
    type BlackboardPayload = <ipc::Service as iceoryx2::service::Service>::BlackboardPayload;
    type UniqueId = <ipc::Service as iceoryx2::service::Service>::UniqueId;
}

impl iceoryx2::service::internal::ServiceInternal<FutexTransport> for FutexTransport {}
