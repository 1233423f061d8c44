// jemalloc's settings for every fleetmap command, read by jemalloc at start
// (its documented `malloc_conf` symbol; the MALLOC_CONF environment variable
// still overrides them).
//
// A background thread returns freed pages to the system on a timer, and a
// 1 s decay (jemalloc's default is 10 s) keeps what is held unused short:
// without them `serve`'s resident memory follows the transient peaks of its
// 64 workers, because an arena only decays its dirty pages when it is used
// again (docs/operations.md, "Soak").
extern "C" {
// NOLINTNEXTLINE: the name and type are jemalloc's interface.
const char* malloc_conf = "background_thread:true,dirty_decay_ms:1000";
}
