/* usmf_id.h: USMF_ID, the prefix of every external name (usmf_ns.h). This one is for the helpers
 * compiled on their own, outside any FMU (the tests of the runtime and the laws); each native FMU's
 * sources/ carry a generated usmf_id.h naming the model instead (#define USMF_ID BCITSMC). */
#ifndef USMF_ID_H
#define USMF_ID_H
#define USMF_ID usmforce
#endif
