//! `aifm-server`: serve shards of aifm environments over iceoryx2 shared memory.
//! See `aifm-server --help` and `docs/shm_protocol.md`.

use clap::Parser;

fn main() {
    let args = aifm_shm::server::ServerArgs::parse();
    if let Err(e) = aifm_shm::server::run(args) {
        eprintln!("aifm-server: {e}");
        std::process::exit(2);
    }
}
