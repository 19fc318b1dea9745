//! `arm-cli recover` on any bytes: an error, or a complete MCAP file that a summary-based
//! reader and a linear reader both open, holding exactly the messages it reports.
#![no_main]

use arm::record::recover::recover_stream;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok((rec, out)) =
        recover_stream(std::io::Cursor::new(data), std::io::Cursor::new(Vec::new()))
    else {
        return;
    };
    let bytes = out.into_inner();
    let summary = mcap::Summary::read(&bytes)
        .expect("the summary reads")
        .expect("a recovered file has a summary");
    let stats = summary.stats.expect("and statistics");
    assert_eq!(stats.message_count, rec.message_count());
    let mut n = 0u64;
    for m in mcap::MessageStream::new(&bytes).expect("the file opens") {
        m.expect("every message reads");
        n += 1;
    }
    assert_eq!(n, rec.message_count());
});
