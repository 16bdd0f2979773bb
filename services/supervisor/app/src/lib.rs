//! pns-supervisor
