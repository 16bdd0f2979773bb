//! pns-ipc
