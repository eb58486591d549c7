// ThreadSanitizer's built-in suppressions for test_client (read by TSan at start-up; an unused
// function in other builds). libzmq is not instrumented, so TSan cannot see the synchronisation
// inside it — its lock-free pipes between the caller's thread and its I/O thread, the reference
// counts of message buffers — and a buffer handed through it (a frame sent, a reply received)
// reads as a race with the I/O thread that frees or fills it. Only reports with a libzmq frame in
// one of their stacks are suppressed: a race in our own code (the seqlock, the segment, the tests'
// threads) is still reported.
extern "C" const char* __tsan_default_suppressions() { return "race:libzmq.so\n"; }
