//! Printing that never panics. `println!` and `eprintln!` panic when their stream is
//! closed (a pipe whose reader left, a closed descriptor); rally's output goes through
//! these instead, which drop what cannot be written.

/// A line on stdout, dropped if stdout is gone.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// A line on stderr, dropped if stderr is gone.
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}
