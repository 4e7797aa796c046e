//! Acquisition: drains the FIFO at the watermark period (or on the data-ready
//! GPIO line), stamps samples with CLOCK_MONOTONIC and hands batches to a
//! bounded SPSC ring without ever blocking on its consumer.
