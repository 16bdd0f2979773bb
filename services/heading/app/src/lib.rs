//! pns-heading
