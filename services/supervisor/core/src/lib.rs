//! pns-supervisor-core
