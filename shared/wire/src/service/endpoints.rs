//! The ends of a channel: [`Sender`] (publisher and notifier), [`Reader`] (subscriber) and
//! [`Receiver`] (subscriber and wake-up listener).

use super::*;

/// The writing end of a channel: publisher plus notifier.
pub struct Sender<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static> {
    pub(super) name: String,
    pub(super) publisher: Publisher<Svc, P, H>,
    pub(super) notifier: Notifier<Svc>,
    /// Records one sample may carry (bulk topics; [`MAX_RECORDS`] unless sized).
    pub(super) capacity: usize,
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Sender<P, H> {
    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Wakes the readers without sending (the sample was sent through [`Sender::publisher`]).
    pub fn notify(&self) -> Result<()> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| transfer_error(&self.name, "notify", e))
    }
    /// Connects to subscribers that appeared since the last send, delivering history to late
    /// joiners now rather than on the next send.
    pub fn update_connections(&self) -> Result<()> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| transfer_error(&self.name, "update connections", e))
    }
    /// The underlying iceoryx2 publisher.
    pub fn publisher(&self) -> &Publisher<Svc, P, H> {
        &self.publisher
    }
}

impl<M: Debug + ZeroCopySend + Copy> Sender<M, ()> {
    /// Sends `msg` (small: written straight into the loaned sample) and wakes the readers.
    /// Returns the number of subscribers reached.
    pub fn send(&self, msg: &M) -> Result<usize> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| transfer_error(&self.name, "loan", e))?;
        let n = sample
            .write_payload(*msg)
            .send()
            .map_err(|e| transfer_error(&self.name, "send", e))?;
        self.notify()?;
        Ok(n)
    }
}

impl<M: Debug + ZeroCopySend + Copy> Sender<M, ()> {
    /// Sends `msg` without waking anyone: for messages a reader collects after another wake-up
    /// (see the per-tick protocol in the supervisor's pipeline).
    pub fn send_quiet(&self, msg: &M) -> Result<usize> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| transfer_error(&self.name, "loan", e))?;
        sample
            .write_payload(*msg)
            .send()
            .map_err(|e| transfer_error(&self.name, "send", e))
    }
}

impl<E: Record> Sender<[E], Header> {
    /// This sender with room for `records` records a sample (the scenario's bound, from
    /// [`rfs::stages::Capacity`]); a larger sample is refused with
    /// [`WireError::CountOverCapacity`] naming the topic.
    pub fn with_capacity(mut self, records: usize) -> Self {
        self.capacity = records.clamp(1, MAX_RECORDS);
        self
    }

    /// Publishes `header.count` records written in place: `fill(i)` yields record `i`, which
    /// goes straight into the loaned shared memory. Wakes the readers. Returns the number of
    /// subscribers reached.
    pub fn publish(&self, header: Header, fill: impl FnMut(usize) -> E) -> Result<usize> {
        let reached = self.publish_quiet(header, fill)?;
        self.notify()?;
        Ok(reached)
    }

    /// [`Sender::publish`] without waking the readers: a stage publishes its outputs quietly and
    /// wakes the next stage with [`Sender::notify`] only after its snapshot and done report are
    /// out, so whoever is woken finds everything causally earlier already in place.
    pub fn publish_quiet(&self, header: Header, fill: impl FnMut(usize) -> E) -> Result<usize> {
        let n = header.count as usize;
        if n > self.capacity {
            return Err(WireError::CountOverCapacity {
                topic: self.name.clone(),
                count: n as u64,
                capacity: self.capacity as u64,
            });
        }
        let mut sample = self
            .publisher
            .loan_slice_uninit(n)
            .map_err(|e| transfer_error(&self.name, "loan", e))?;
        *sample.user_header_mut() = header;
        sample
            .write_from_fn(fill)
            .send()
            .map_err(|e| transfer_error(&self.name, "send", e))
    }

    /// Publishes a slice of records (copying them into the loaned sample).
    pub fn publish_slice(&self, mut header: Header, records: &[E]) -> Result<usize> {
        header.count = u32::try_from(records.len()).unwrap_or(u32::MAX);
        self.publish(header, |i| records[i])
    }

    /// [`Sender::publish_slice`] without waking the readers (see [`Sender::publish_quiet`]).
    pub fn publish_slice_quiet(&self, mut header: Header, records: &[E]) -> Result<usize> {
        header.count = u32::try_from(records.len()).unwrap_or(u32::MAX);
        self.publish_quiet(header, |i| records[i])
    }
}

impl Sender<[Component], Header> {
    /// Publishes `m` for `tick`, every component written in place into shared memory.
    pub fn publish_mixture(&self, run: RunId, tick: u64, flags: u32, m: &Mixture) -> Result<usize> {
        let reached = self.publish_mixture_quiet(run, tick, flags, m)?;
        self.notify()?;
        Ok(reached)
    }

    /// [`Sender::publish_mixture`] without waking the readers (see [`Sender::publish_quiet`]).
    pub fn publish_mixture_quiet(
        &self,
        run: RunId,
        tick: u64,
        flags: u32,
        m: &Mixture,
    ) -> Result<usize> {
        let mut h = mixture_header(m, run.0, tick);
        h.flags = flags;
        self.publish_quiet(h, |i| component_of(m, i))
    }
}

/// The reading end of a channel without a wake-up: a subscriber alone. For readers that
/// collect a topic after something else woke them (the supervisor reads a tick's outputs after
/// every done report arrived), so no notification has to be drained.
pub struct Reader<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static> {
    pub(super) name: String,
    pub(super) subscriber: Subscriber<Svc, P, H>,
}

/// The reading end of a channel: subscriber plus wake-up listener. Dereferences to its
/// [`Reader`] for receiving.
pub struct Receiver<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend + 'static> {
    pub(super) reader: Reader<P, H>,
    pub(super) listener: Listener<Svc>,
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> core::ops::Deref for Receiver<P, H> {
    type Target = Reader<P, H>;
    fn deref(&self) -> &Reader<P, H> {
        &self.reader
    }
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Receiver<P, H> {
    /// The wake-up listener (attach it to a [`crate::Waiter`]).
    pub fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }
    /// The subscriber part.
    pub fn reader(&self) -> &Reader<P, H> {
        &self.reader
    }
}

impl<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend> Reader<P, H> {
    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The underlying iceoryx2 subscriber.
    pub fn subscriber(&self) -> &Subscriber<Svc, P, H> {
        &self.subscriber
    }
    /// True when samples are waiting.
    pub fn has_samples(&self) -> Result<bool> {
        self.subscriber
            .has_samples()
            .map_err(|e| transfer_error(&self.name, "receive", e))
    }
}

impl<M: Debug + ZeroCopySend + Copy> Reader<M, ()> {
    /// The next message, copied out (fixed-size topics are small), or `None`.
    pub fn try_recv(&self) -> Result<Option<M>> {
        match self.subscriber.receive() {
            Ok(Some(s)) => Ok(Some(*s.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(transfer_error(&self.name, "receive", e)),
        }
    }
}

/// A received bulk sample: header and records live in shared memory until it is dropped.
pub type BulkSample<E> = Sample<Svc, [E], Header>;

impl<E: Record> Reader<[E], Header> {
    /// The next sample, validated against `expect` (schema, run, tick, count, dimension,
    /// finiteness), or `None` when nothing is pending.
    pub fn try_recv(&self, expect: &Expect) -> Result<Option<BulkSample<E>>> {
        match self.subscriber.receive() {
            Ok(Some(s)) => {
                validate(&self.name, s.user_header(), s.payload(), expect)?;
                Ok(Some(s))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(transfer_error(&self.name, "receive", e)),
        }
    }

    /// The next sample without validation (the caller validates after looking at the tick).
    pub fn try_recv_raw(&self) -> Result<Option<BulkSample<E>>> {
        self.subscriber
            .receive()
            .map_err(|e| transfer_error(&self.name, "receive", e))
    }

    /// The newest pending sample (older ones are dropped unread), validated, or `None`.
    pub fn latest(&self, expect: &Expect) -> Result<Option<BulkSample<E>>> {
        let mut last = None;
        loop {
            match self.subscriber.receive() {
                Ok(Some(s)) => last = Some(s),
                Ok(None) => break,
                Err(e) => return Err(transfer_error(&self.name, "receive", e)),
            }
        }
        if let Some(s) = &last {
            validate(&self.name, s.user_header(), s.payload(), expect)?;
        }
        Ok(last)
    }
}

impl Reader<[Component], Header> {
    /// Receives the next mixture into `out` (allocations reused). `Ok(false)` when nothing is
    /// pending.
    pub fn recv_mixture_into(&self, expect: &Expect, out: &mut Mixture) -> Result<bool> {
        match self.subscriber.receive() {
            Ok(Some(s)) => {
                read_mixture_into(&self.name, s.user_header(), s.payload(), expect, out)?;
                Ok(true)
            }
            Ok(None) => Ok(false),
            Err(e) => Err(transfer_error(&self.name, "receive", e)),
        }
    }
}
